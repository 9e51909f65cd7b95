//! `hmd2_locate` while the worker runs inference: a feeder thread streams a synthetic walk
//! (head samples at 60 Hz in real time, scene points) into a tracker with h = 10 and the
//! shipped model (`models/DEFAULT`, else the tiny test package), so that a window runs every
//! 167 ms on the worker; the benchmark thread calls `hmd2_locate` (META full body, 84 joints)
//! at display times 20 ms ahead of the newest sample.
//!
//! Two measurements: criterion's (mean per call), and a percentile table from 200,000 single
//! timed calls (p50, p99, p99.9, max) printed on stderr, which is what the latency contract is
//! about. `cargo bench -p hmd2-ffi --bench locate`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use hmd2_ffi::{Hmd2JointLocation, Hmd2JointSet, Hmd2LocateInfo, LiveConfig, LiveTracker};

fn checkout() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn package() -> PathBuf {
    hmd2_infer::package::default_model()
        .ok()
        .flatten()
        .unwrap_or_else(|| checkout().join("crates/hmd2-infer/tests/data/tiny-diffusion"))
}

struct Load {
    tracker: Arc<LiveTracker>,
    stop: Arc<AtomicBool>,
    newest_ns: Arc<AtomicI64>,
    feeder: Option<std::thread::JoinHandle<(u64, u64)>>,
}

impl Load {
    fn start() -> Self {
        if std::env::var_os(hmd2_infer::runtime::ORT_DYLIB_ENV).is_none() {
            if let Some(lib) = hmd2_infer::runtime::find_in_venv(&checkout().join(".venv")) {
                hmd2_infer::runtime::set_library_path(lib).unwrap();
            }
        }
        let pkg = package();
        eprintln!("package: {}", pkg.display());
        let tracker =
            Arc::new(LiveTracker::new(&pkg, &LiveConfig { latency: Some(10), ..Default::default() }).unwrap());
        let n = 20_000;
        let side = hmd2_voxel::synthetic::building_side_m(n);
        let points = hmd2_voxel::synthetic::building(n, 3);
        let heads = hmd2_voxel::synthetic::walk(side, 60 * 600, 3);
        #[allow(non_snake_case)]
        let T_head_device = hmd2_core::calibration::default_T_device_head().inverse();
        tracker.push_points(points).unwrap();
        let (stop, newest_ns) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicI64::new(0)));
        let feeder = {
            let (t, stop, newest) = (tracker.clone(), stop.clone(), newest_ns.clone());
            std::thread::spawn(move || {
                let start = Instant::now();
                let (mut pushed, mut full) = (0u64, 0u64);
                for (i, h) in heads.iter().enumerate() {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let t_ns = i as i64 * 1_000_000_000 / 60;
                    let due = Duration::from_nanos(t_ns as u64);
                    if let Some(wait) = due.checked_sub(start.elapsed()) {
                        std::thread::sleep(wait);
                    }
                    match t.push_head_pose(t_ns, *h * T_head_device, 1.0) {
                        Ok(()) => pushed += 1,
                        Err(hmd2_ffi::FfiError::QueueFull) => full += 1,
                        Err(e) => panic!("{e}"),
                    }
                    newest.store(t_ns, Ordering::Release);
                }
                (pushed, full)
            })
        };
        // Wait for the first finalised frames (T = window frames, then h).
        let t0 = Instant::now();
        while tracker.frames_out().0 < 20 {
            assert!(t0.elapsed() < Duration::from_secs(120), "no frame finalised in 2 min");
            std::thread::sleep(Duration::from_millis(50));
        }
        Load { tracker, stop, newest_ns, feeder: Some(feeder) }
    }

    fn display_time(&self) -> i64 {
        self.newest_ns.load(Ordering::Acquire) + 20_000_000
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(f) = self.feeder.take() {
            let (pushed, full) = f.join().unwrap();
            eprintln!("feeder: {pushed} samples pushed, {full} refused (queue full)");
        }
        eprintln!("frames finalised: {}", self.tracker.frames_out().0);
    }
}

fn locate(c: &mut Criterion) {
    let load = Load::start();
    let set = Hmd2JointSet::XrMetaFullBody;
    let mut out = [Hmd2JointLocation::default(); 84];
    let mut info = Hmd2LocateInfo::default();

    // Percentiles of single calls.
    let frames0 = load.tracker.frames_out().0;
    let mut ns = Vec::with_capacity(200_000);
    let mut extrapolated = 0i64;
    for _ in 0..200_000 {
        let t = load.display_time();
        let s = Instant::now();
        load.tracker.locate(t, set, &mut out, &mut info).unwrap();
        ns.push(s.elapsed().as_nanos() as u64);
        extrapolated = extrapolated.max(info.body_extrapolation_ns);
        assert_eq!(info.is_active, 1);
    }
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() as f64 * p) as usize).min(ns.len() - 1)] as f64 / 1e3;
    eprintln!(
        "hmd2_locate (84 joints) while the worker runs inference, {} calls over {} finalised frames: \
         p50 {:.2} µs, p99 {:.2} µs, p99.9 {:.2} µs, max {:.1} µs; body extrapolation up to {:.0} ms",
        ns.len(),
        load.tracker.frames_out().0 - frames0,
        q(0.5),
        q(0.99),
        q(0.999),
        *ns.last().unwrap() as f64 / 1e3,
        extrapolated as f64 / 1e6,
    );
    assert!(load.tracker.frames_out().0 > frames0, "the worker finalised frames during the measurement");

    c.bench_function("hmd2_locate META 84 joints, worker busy (h = 10)", |b| {
        b.iter(|| {
            load.tracker.locate(std::hint::black_box(load.display_time()), set, &mut out, &mut info).unwrap();
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(50).measurement_time(Duration::from_secs(5));
    targets = locate
}
criterion_main!(benches);
