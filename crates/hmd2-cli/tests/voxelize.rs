//! `hmd2 voxelize` on the real Aria sample: a `[frames, 10, 10, 10]` float32 array at 60 Hz, the
//! same (max |diff| ≤ 1e-6) for `--backend cpu` and `--backend gpu`, with frames/s printed.

use std::path::{Path, PathBuf};
use std::process::Command;

fn sample() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/aria-mps-sample");
    p.is_dir().then_some(p)
}

/// Runs the CLI; `None` when the GPU backend has no adapter here (and CI does not require one).
fn voxelize(seq: &Path, backend: &str, out: &Path) -> Option<(Vec<u64>, Vec<f32>)> {
    let res = Command::new(env!("CARGO_BIN_EXE_hmd2"))
        .args(["voxelize", "--sequence"])
        .arg(seq)
        .args(["--backend", backend, "--out"])
        .arg(out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&res.stdout);
    let stderr = String::from_utf8_lossy(&res.stderr);
    if !res.status.success() {
        let ci = std::env::var_os("CI").is_some_and(|v| !v.is_empty() && v != "false")
            || std::env::var_os("HMD2_REQUIRE_GPU").is_some_and(|v| v != "0");
        if backend == "gpu" && stderr.contains("no GPU available") && !ci {
            eprintln!("skipped the gpu backend: {stderr}");
            return None;
        }
        panic!("hmd2 voxelize --backend {backend} failed:\n{stdout}\n{stderr}");
    }
    assert!(stdout.contains("frames/s"), "{stdout}");
    let bytes = std::fs::read(out).unwrap();
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
    let shape = npy.shape().to_vec();
    Some((shape, npy.into_vec::<f32>().unwrap()))
}

#[test]
fn cpu_and_gpu_backends_agree_on_the_aria_sample() {
    let Some(seq) = sample() else {
        eprintln!("skipped: ../shared/data/aria-mps-sample not found");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (shape, cpu) = voxelize(&seq, "cpu", &tmp.path().join("cpu.npy")).unwrap();
    // 11.4 s at 60 Hz.
    assert_eq!(shape.len(), 4);
    assert!((680..=690).contains(&shape[0]), "{shape:?}");
    assert_eq!(&shape[1..], &[10, 10, 10]);
    assert!(cpu.iter().all(|v| (0.0..=0.1).contains(v)));
    assert!(cpu.iter().any(|&v| v < 0.05));
    let Some((gshape, gpu)) = voxelize(&seq, "gpu", &tmp.path().join("gpu.npy")) else { return };
    assert_eq!(gshape, shape);
    let diff = cpu.iter().zip(&gpu).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(diff <= 1e-6, "max |cpu − gpu| = {diff}");
}

/// The output is checked before any work: the sequence's own files are never overwritten, even
/// with `--force` (the trajectory was once replaced by a voxel grid this way). The sequence is a
/// stand-in made here, so a regression could never damage real data.
#[test]
fn refuses_to_write_over_or_inside_the_input_sequence() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = tmp.path().join("seq");
    std::fs::create_dir_all(seq.join("trajectory")).unwrap();
    let traj = seq.join("trajectory/closed_loop_trajectory.csv");
    std::fs::write(&traj, "tracking_timestamp_us\n").unwrap();
    for out in [traj.clone(), seq.join("trajectory/summary.npy")] {
        let res = Command::new(env!("CARGO_BIN_EXE_hmd2"))
            .args(["voxelize", "--force", "--sequence"])
            .arg(&seq)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&res.stderr);
        assert!(!res.status.success(), "{} was accepted as an output", out.display());
        assert!(stderr.contains("input"), "{stderr}");
    }
    assert_eq!(std::fs::read_to_string(&traj).unwrap(), "tracking_timestamp_us\n");
    assert!(!seq.join("trajectory/summary.npy").exists());
}
