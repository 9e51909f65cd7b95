//! A plain-`cargo test` stand-in for the fuzz targets in `fuzz/` (which need nightly): a few
//! hundred inputs derived from the real files — truncated at random points, bytes flipped or
//! replaced, ranges deleted or duplicated, numbers swapped for extreme values, headers with absurd
//! counts — go through the BVH, trajectory-CSV and MVNX readers. Errors are expected; a panic (or
//! an allocation sized from a header) is a bug. Seeded, so a failure names a reproducible case.

use std::io::Read;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use hmd2_core::io::aria::read_trajectory_from_reader;
use hmd2_core::io::bvh::{parse_bvh, write_bvh_file_to, write_bvh_to, BvhOptions, BvhWriteOptions};
use hmd2_core::io::mvnx::read_mvnx;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// Mutations per seed; `HMD2_NO_PANIC_CASES=N` runs more locally.
fn cases_per_seed() -> usize {
    std::env::var("HMD2_NO_PANIC_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(150)
}

fn shared(rel: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel);
    p.exists().then_some(p)
}

fn read_text(path: &Path) -> String {
    let mut s = String::new();
    hmd2_core::io::open_maybe_gz(path).unwrap().read_to_string(&mut s).unwrap();
    s
}

/// The first `lines` lines of a text (keeps the seeds small, so mutations hit every part).
fn head(text: &str, lines: usize) -> String {
    text.lines().take(lines).map(|l| format!("{l}\n")).collect()
}

/// A BVH cut to its first `frames` frames, with `Frames:` fixed to match.
fn bvh_head(text: &str, frames: usize) -> String {
    let mut out = String::new();
    let mut left = None;
    for line in text.lines() {
        if left == Some(0) {
            break;
        }
        if line.trim_start().starts_with("Frames:") {
            out.push_str(&format!("Frames: {frames}\n"));
            continue;
        }
        out.push_str(line);
        out.push('\n');
        if let Some(n) = left.as_mut() {
            *n -= 1;
        } else if line.trim_start().starts_with("Frame Time") {
            left = Some(frames);
        }
    }
    out
}

const SMALL_BVH: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Head
  {
    OFFSET 0 50 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 10 20 30
1 91 0 5 0 0 10 20 30
";

const SMALL_CSV: &str = "graph_uid,tracking_timestamp_us,utc_timestamp_ns,tx_world_device,ty_world_device,tz_world_device,qx_world_device,qy_world_device,qz_world_device,qw_world_device,quality_score,gravity_x_world,gravity_y_world,gravity_z_world
g,10,0,0,0,0,0,0,0,1,1,0,0,-9.81
g,20,0,1,2,3,0.5,0.5,0.5,0.5,1,0,0,-9.81
";

/// One mutation of `seed` bytes.
fn mutate(rng: &mut StdRng, seed: &[u8]) -> Vec<u8> {
    let mut b = seed.to_vec();
    let interesting: &[&[u8]] = &[
        b"nan",
        b"inf",
        b"-0",
        b"1e39",
        b"99999999999999999999",
        b"18446744073709551615",
        b"4294967295",
        b"{",
        b"}",
        b"\n",
        b"",
        b",",
        b"\"",
        b"<",
        b"/>",
        b"End Site",
        b"JOINT x",
        b"CHANNELS 7",
        b"\xff\xfe",
    ];
    let rounds = rng.gen_range(1..=4);
    for _ in 0..rounds {
        if b.is_empty() {
            b.extend_from_slice(seed);
        }
        let at = rng.gen_range(0..b.len());
        match rng.gen_range(0..7) {
            // Truncate.
            0 => b.truncate(at),
            // Flip a byte.
            1 => b[at] ^= 1 << rng.gen_range(0..8),
            // Replace a byte with anything.
            2 => b[at] = rng.gen(),
            // Delete a range.
            3 => {
                let end = (at + rng.gen_range(1..64)).min(b.len());
                b.drain(at..end);
            }
            // Duplicate a range.
            4 => {
                let end = (at + rng.gen_range(1..256)).min(b.len());
                let piece = b[at..end].to_vec();
                let to = rng.gen_range(0..=b.len());
                b.splice(to..to, piece);
            }
            // Replace the token at `at` with an interesting one.
            _ => {
                let is_sep = |c: u8| c.is_ascii_whitespace() || c == b',' || c == b'<' || c == b'>';
                let start = b[..at].iter().rposition(|&c| is_sep(c)).map_or(0, |i| i + 1);
                let end = b[at..].iter().position(|&c| is_sep(c)).map_or(b.len(), |i| at + i);
                let with = interesting[rng.gen_range(0..interesting.len())];
                b.splice(start..end, with.iter().copied());
            }
        }
    }
    b
}

/// Runs `f` on every case; reports the first panic with the case that caused it.
fn run_cases(name: &str, seeds: &[Vec<u8>], rng_seed: u64, mut f: impl FnMut(&[u8])) {
    let mut rng = StdRng::seed_from_u64(rng_seed);
    let mut cases: Vec<Vec<u8>> = seeds.to_vec();
    for s in seeds {
        // Every truncation point of small seeds, a spread of them for large ones.
        let step = (s.len() / 60).max(1);
        cases.extend((0..s.len()).step_by(step).map(|k| s[..k].to_vec()));
        cases.extend((0..cases_per_seed()).map(|_| mutate(&mut rng, s)));
    }
    for (i, case) in cases.iter().enumerate() {
        if catch_unwind(AssertUnwindSafe(|| f(case))).is_err() {
            panic!("{name}: case {i} panicked; input: {:?}", String::from_utf8_lossy(case));
        }
    }
    eprintln!("{name}: {} cases, no panic", cases.len());
}

fn bvh_case(bytes: &[u8]) {
    let text = String::from_utf8_lossy(bytes);
    if let Ok(file) = parse_bvh(&text, Path::new("case.bvh")) {
        let _ = write_bvh_file_to(std::io::sink(), &file);
        if let Ok(m) = file.to_motion(&BvhOptions::default()) {
            let _ = m.global_positions();
            let _ = write_bvh_to(std::io::sink(), &m, &BvhWriteOptions::default());
        }
    }
}

#[test]
fn bvh_parser_never_panics() {
    let mut seeds = vec![SMALL_BVH.as_bytes().to_vec()];
    if let Some(p) = shared("bandai-namco/dataset-1/data/dataset-1_bow_active_001.bvh.gz") {
        seeds.push(bvh_head(&read_text(&p), 3).into_bytes());
    }
    if let Some(p) = shared("xsens-mvnx-sample/test_mocap.bvh") {
        seeds.push(bvh_head(&read_text(&p), 3).into_bytes());
    }
    // Hand-made nasties: absurd counts must not allocate from the header.
    for evil in [
        SMALL_BVH.replace("Frames: 2", "Frames: 18446744073709551615"),
        SMALL_BVH.replace("Frames: 2", "Frames: 4000000000"),
        SMALL_BVH.replace("CHANNELS 3", "CHANNELS 18446744073709551615"),
        SMALL_BVH.replace("Frame Time: 0.0333333", "Frame Time: 1e-300"),
        format!("HIERARCHY\nROOT a\n{}", "{\nOFFSET 0 0 0\nJOINT b\n".repeat(5000)),
    ] {
        bvh_case(evil.as_bytes());
        seeds.push(evil.into_bytes());
    }
    for s in &seeds[1..3.min(seeds.len())] {
        // The real seeds themselves parse.
        assert!(parse_bvh(std::str::from_utf8(s).unwrap(), Path::new("seed.bvh")).is_ok());
    }
    run_cases("bvh", &seeds, 1, bvh_case);
}

#[test]
fn trajectory_csv_reader_never_panics() {
    let mut seeds = vec![SMALL_CSV.as_bytes().to_vec()];
    if let Some(p) = shared("aria-mps-sample/trajectory/closed_loop_trajectory.csv") {
        seeds.push(head(&read_text(&p), 40).into_bytes());
    }
    run_cases("csv_trajectory", &seeds, 2, |b| {
        let _ = read_trajectory_from_reader(b, Path::new("case.csv"));
    });
}

#[test]
fn mvnx_reader_never_panics() {
    let Some(p) = shared("xsens-mvnx-sample/test_mocap.mvnx") else { return };
    // The header, the three calibration frames and two normal frames, then the closing tags.
    let text = read_text(&p);
    let cut = text.match_indices("<frame ").nth(5).map_or(text.len(), |(i, _)| i);
    let seed = format!("{}</frames>\n</subject>\n</mvnx>\n", &text[..cut]).into_bytes();
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("case.mvnx");
    let mut rng = StdRng::seed_from_u64(3);
    let mut cases = vec![seed.clone()];
    cases.extend((0..60).map(|_| mutate(&mut rng, &seed)));
    cases.extend((1..20).map(|k| seed[..seed.len() * k / 20].to_vec()));
    for (i, case) in cases.iter().enumerate() {
        std::fs::write(&path, case).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| {
            if let Ok(rec) = read_mvnx(&path) {
                let _ = rec.to_motion();
            }
        }));
        assert!(r.is_ok(), "mvnx case {i} panicked");
    }
    // The untouched seed reads.
    std::fs::write(&path, &seed).unwrap();
    assert_eq!(read_mvnx(&path).unwrap().frames(), 2);
}
