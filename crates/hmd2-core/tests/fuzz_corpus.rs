//! Replays the committed fuzz corpora (`fuzz/corpus/<target>/`, minimised by `cargo fuzz cmin`)
//! and the regression inputs (`fuzz/regressions/<target>/`, inputs that once crashed or hung)
//! through the same readers as the cargo-fuzz targets, on stable, in the normal test build: none
//! may panic (errors are fine). The `manifest` target's inputs replay in hmd2-infer's tests.

use std::path::{Path, PathBuf};

use hmd2_core::io::aria::{check_trajectory_limits, read_points, read_points_from_reader, read_trajectory_from_reader};
use hmd2_core::io::bvh::{parse_bvh, write_bvh_file_to, write_bvh_to, BvhOptions, BvhWriteOptions};
use hmd2_core::io::gltf::glb_to_motion;
use hmd2_core::io::limits::limits;

/// Every file of `fuzz/corpus/<target>/` and `fuzz/regressions/<target>/`.
fn inputs(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz");
    let mut out = Vec::new();
    for dir in [fuzz.join("corpus").join(target), fuzz.join("regressions").join(target)] {
        let Ok(rd) = std::fs::read_dir(&dir) else { continue };
        let mut files: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_file()).collect();
        files.sort();
        for f in files {
            let bytes = std::fs::read(&f).unwrap();
            out.push((f, bytes));
        }
    }
    out
}

/// Runs `each` on every input of `target`, naming the input that panicked.
fn replay(target: &str, each: impl Fn(&[u8]) + std::panic::RefUnwindSafe) -> usize {
    let all = inputs(target);
    for (path, bytes) in &all {
        if std::panic::catch_unwind(|| each(bytes)).is_err() {
            panic!("fuzz input {} panicked the `{target}` reader", path.display());
        }
    }
    all.len()
}

fn scratch(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn bvh() {
    replay("bvh", |data| {
        let text = String::from_utf8_lossy(data);
        if let Ok(file) = parse_bvh(&text, Path::new("fuzz.bvh")) {
            let _ = write_bvh_file_to(std::io::sink(), &file);
            if let Ok(motion) = file.to_motion(&BvhOptions::default()) {
                let _ = motion.global_positions();
                let _ = write_bvh_to(std::io::sink(), &motion, &BvhWriteOptions::default());
            }
        }
    });
}

#[test]
fn csv_trajectory() {
    replay("csv_trajectory", |data| {
        let path = Path::new("fuzz.csv");
        if let Ok(t) = read_trajectory_from_reader(data, path) {
            let _ = check_trajectory_limits(&t, path, &limits().trajectory);
        }
    });
}

#[test]
fn csv_points() {
    replay("csv_points", |data| {
        let _ = read_points_from_reader(data, Path::new("fuzz.csv"));
    });
}

#[test]
fn points_gz() {
    let d = tempfile::tempdir().unwrap();
    replay("points_gz", |data| {
        let _ = read_points(&scratch(&d, "semidense_points.csv.gz", data));
    });
}

#[test]
fn mvnx() {
    let d = tempfile::tempdir().unwrap();
    replay("mvnx", |data| {
        if let Ok(rec) = hmd2_core::io::mvnx::read_mvnx(&scratch(&d, "fuzz.mvnx", data)) {
            let _ = rec.bone_offsets_from_points();
            let _ = rec.to_motion().map(|m| m.global_positions());
        }
    });
}

#[test]
fn nymeria_npz() {
    let d = tempfile::tempdir().unwrap();
    replay("nymeria_npz", |data| {
        if let Ok(body) = hmd2_core::io::nymeria::read_nymeria_xdata(&scratch(&d, "xdata.npz", data)) {
            let _ = body.to_motion();
        }
    });
}

#[test]
fn motion_npz() {
    let d = tempfile::tempdir().unwrap();
    replay("motion_npz", |data| {
        if let Ok(ms) = hmd2_core::io::motion_npz::read_motions_npz(&scratch(&d, "motion.npz", data)) {
            ms.iter().take(2).for_each(|m| drop(m.global_positions()));
        }
    });
}

#[test]
fn glb() {
    replay("glb", |data| {
        let _ = glb_to_motion(data, Path::new("fuzz.glb")).map(|m| m.global_positions());
    });
}
