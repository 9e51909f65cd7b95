//! `examples/c/stream.c`, built by the system C compiler against `include/hmd2.h` and this
//! crate's `cdylib`:
//! 1. it streams the real Aria sample through the C API, and its finalised bodies equal the Rust
//!    [`Tracker`]'s on the same input (same samples, same point batches in the same order);
//! 2. it runs under valgrind's leak checker without a definite or indirect leak (required when
//!    `HMD2_REQUIRE_LEAK_CHECK=1`, as in CI; skipped with a message when valgrind is missing).

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::{Quat, Vec3};
use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::Iso3;
use hmd2_infer::tracker::{HeadSample, Tracker, TrackerConfig};
use hmd2_infer::{Engine, EngineOptions, ModelPackage};

fn checkout() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().unwrap()
}

fn sample_dir() -> PathBuf {
    checkout().join("../shared/data/aria-mps-sample/trajectory")
}

fn tiny() -> PathBuf {
    checkout().join("crates/hmd2-infer/tests/data/tiny-diffusion")
}

/// ONNX Runtime for this process and the C program: `ORT_DYLIB_PATH`, else the checkout's venv.
fn ort() -> PathBuf {
    let lib = std::env::var_os(hmd2_infer::runtime::ORT_DYLIB_ENV)
        .map(PathBuf::from)
        .or_else(|| hmd2_infer::runtime::find_in_venv(&checkout().join(".venv")))
        .expect("ONNX Runtime: set ORT_DYLIB_PATH or run `make venv`");
    hmd2_infer::runtime::set_library_path(&lib).unwrap();
    lib
}

/// Builds the example into a temporary folder (once per test binary).
fn build() -> PathBuf {
    static EXE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    EXE.get_or_init(|| {
        // `cargo test` does not always relink this crate's cdylib, so build it (same profile,
        // same target folder: target/<profile>/deps/c_example-… → target/<profile>).
        let libdir = std::env::current_exe().unwrap().parent().unwrap().parent().unwrap().to_path_buf();
        let mut cargo = Command::new(env!("CARGO"));
        // `--tests`: the same feature set as `cargo test`, so the rlib the tests and doctests link
        // is not rebuilt differently.
        cargo.args(["build", "-p", "hmd2-ffi", "--lib", "--tests"]).current_dir(checkout());
        if libdir.file_name().is_some_and(|n| n == "release") {
            cargo.arg("--release");
        }
        assert!(cargo.status().unwrap().success(), "cargo build -p hmd2-ffi failed");
        assert!(libdir.join("libhmd2_ffi.so").is_file(), "no libhmd2_ffi.so in {}", libdir.display());
        let out = std::env::temp_dir().join(format!("hmd2-ffi-stream-{}", std::process::id()));
        let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
        let status = Command::new(&cc)
            .args(["-std=c11", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-pthread", "-I"])
            .arg(checkout().join("include"))
            .arg(checkout().join("examples/c/stream.c"))
            .arg("-L")
            .arg(&libdir)
            .arg(format!("-Wl,-rpath,{}", libdir.display()))
            .args(["-lhmd2_ffi", "-o"])
            .arg(&out)
            .status()
            .unwrap_or_else(|e| panic!("cannot run the C compiler `{cc}`: {e}"));
        assert!(status.success(), "the C example did not compile");
        out
    })
    .clone()
}

struct Sample {
    t_ns: i64,
    pose: Iso3,
    quality: f32,
}

/// The trajectory and points parsed exactly as stream.c parses them.
fn read_like_the_c_example() -> (Vec<Sample>, Vec<(Vec3, f32, f32)>) {
    let text = std::fs::read_to_string(sample_dir().join("closed_loop_trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let c = [
        "tracking_timestamp_us",
        "tx_world_device",
        "ty_world_device",
        "tz_world_device",
        "qx_world_device",
        "qy_world_device",
        "qz_world_device",
        "qw_world_device",
        "quality_score",
    ]
    .map(col);
    let f = |s: &str| s.parse::<f64>().unwrap() as f32;
    let samples = lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|v| v.len() >= 20)
        .map(|v| Sample {
            t_ns: v[c[0]].parse::<i64>().unwrap() * 1000,
            pose: Iso3::new(
                Quat::from_xyzw(f(v[c[4]]), f(v[c[5]]), f(v[c[6]]), f(v[c[7]])),
                Vec3::new(f(v[c[1]]), f(v[c[2]]), f(v[c[3]])),
            ),
            quality: f(v[c[8]]),
        })
        .collect();
    let out = Command::new("gzip").arg("-dc").arg(sample_dir().join("global_points.csv.gz")).output().unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let c = ["px_world", "py_world", "pz_world", "inv_dist_std", "dist_std"].map(col);
    let points = lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|v| v.len() >= 7)
        .map(|v| (Vec3::new(f(v[c[0]]), f(v[c[1]]), f(v[c[2]])), f(v[c[3]]), f(v[c[4]])))
        .collect();
    (samples, points)
}

#[test]
fn the_c_example_gives_the_rust_trackers_bodies() {
    let lib = ort();
    let seconds = 6.0;
    let exe = build();
    let frames_file = exe.with_extension("frames.txt");
    let out = Command::new(&exe)
        .arg(tiny())
        .arg(sample_dir())
        .arg(seconds.to_string())
        .arg(&frames_file)
        .arg("--fast")
        .env(hmd2_infer::runtime::ORT_DYLIB_ENV, &lib)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "the C example failed");
    assert!(stdout.contains("0 errors"), "locate failed on the render thread");

    // The same input through the Rust tracker.
    let (samples, points) = read_like_the_c_example();
    let engine = Engine::new(ModelPackage::open(&tiny()).unwrap(), &EngineOptions::default()).unwrap();
    let mut tracker = Tracker::new(engine, TrackerConfig { latency: Some(10), ..Default::default() }).unwrap();
    let filter = ConfidenceFilter::default();
    let chunk = points.len().div_ceil(10);
    let (mut next_chunk, mut next_points_s) = (0, 0.0);
    let t0 = samples[0].t_ns;
    let mut bodies = Vec::new();
    for s in &samples {
        let t = (s.t_ns - t0) as f64 * 1e-9;
        if t > seconds {
            break;
        }
        if t >= next_points_s && next_chunk < points.len() {
            let n = chunk.min(points.len() - next_chunk);
            let batch: Vec<Vec3> =
                points[next_chunk..next_chunk + n].iter().filter(|p| filter.passes(p.1, p.2)).map(|p| p.0).collect();
            if !batch.is_empty() {
                tracker.add_points(&batch);
            }
            next_chunk += n;
            next_points_s += 1.0;
        }
        let pose = Iso3::new(hmd2_ffi::unit(s.pose.rotation), s.pose.translation);
        let time_s = (s.t_ns as i128 - t0 as i128) as f64 * 1e-9;
        tracker.push(HeadSample { time_s, T_world_device: pose, quality: s.quality, image_embedding: None }).unwrap();
        tracker.drain_into(&mut bodies);
    }
    tracker.flush().unwrap();
    tracker.drain_into(&mut bodies);
    let text = std::fs::read_to_string(&frames_file).unwrap();
    let c_frames: Vec<Vec<f64>> =
        text.lines().map(|l| l.split(' ').map(|x| x.parse::<f64>().unwrap()).collect()).collect();
    assert!(bodies.len() > 200, "{} Rust frames", bodies.len());
    assert_eq!(c_frames.len(), bodies.len(), "frames through C vs Rust");
    let stage = hmd2_ffi::y_up();
    let (mut worst, mut worst_pos, mut first_bad) = (0.0f32, 0.0f32, None);
    for (i, (c, r)) in c_frames.iter().zip(&bodies).enumerate() {
        let t_ns = t0 + (r.time_s * 1e9).round() as i64;
        assert_eq!(c[0] as i64, t_ns, "frame time");
        for (k, g) in r.T_world_joint.iter().enumerate() {
            let p = stage * *g;
            let v = &c[1 + 7 * k..8 + 7 * k];
            let pos = Vec3::new(v[4] as f32, v[5] as f32, v[6] as f32);
            let q = Quat::from_xyzw(v[0] as f32, v[1] as f32, v[2] as f32, v[3] as f32);
            let (dp, dq) = (pos.distance(p.translation), (q - p.rotation).length().min((q + p.rotation).length()));
            if (dp.max(dq) >= 1e-5) && first_bad.is_none() {
                first_bad = Some((i, k, dp, dq));
            }
            worst = worst.max(dp).max(dq);
            worst_pos = worst_pos.max(dp);
        }
    }
    eprintln!(
        "{} frames; largest difference C vs Rust: {worst:e} (position {worst_pos:e} m); first over 1e-5: {first_bad:?}",
        bodies.len()
    );
    assert!(worst < 1e-5, "the C API's bodies differ from the Rust tracker's by {worst}");
}

#[test]
fn the_c_example_does_not_leak_under_valgrind() {
    let required = std::env::var_os("HMD2_REQUIRE_LEAK_CHECK").is_some_and(|v| v == "1");
    if Command::new("valgrind").arg("--version").output().is_err() {
        assert!(!required, "HMD2_REQUIRE_LEAK_CHECK=1 but valgrind is not installed");
        eprintln!("valgrind is not installed: leak check skipped (set HMD2_REQUIRE_LEAK_CHECK=1 to require it)");
        return;
    }
    let lib = ort();
    let exe = build();
    let out = Command::new("valgrind")
        .arg(format!("--suppressions={}", checkout().join("examples/c/valgrind.supp").display()))
        .args([
            "--leak-check=full",
            "--show-leak-kinds=definite,indirect",
            "--errors-for-leak-kinds=definite,indirect",
            "--error-exitcode=99",
        ])
        .arg(&exe)
        .arg(tiny())
        .arg(sample_dir())
        .args(["1", "--fast"])
        .env(hmd2_infer::runtime::ORT_DYLIB_ENV, &lib)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let summary: String =
        stderr.lines().filter(|l| l.contains("lost:") || l.contains("ERROR SUMMARY")).collect::<Vec<_>>().join("\n");
    eprintln!("{}\n{summary}", String::from_utf8_lossy(&out.stdout));
    assert!(out.status.success(), "valgrind reported a leak or an error (exit {:?}):\n{stderr}", out.status.code());
    assert!(stderr.contains("definitely lost: 0 bytes") || stderr.contains("no leaks are possible"), "{summary}");
}
