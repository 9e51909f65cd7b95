//! `cargo bench -p hmd2-infer`: one denoiser step, one window (all DDIM steps), one tracker push
//! at h = 10, on the tiny random package (set HMD2_BENCH_PACKAGE to a package folder for a real
//! one). One intra-op thread per session.

use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use hmd2_core::Iso3;
use hmd2_infer::engine::{sample_rngs, WindowConditions};
use hmd2_infer::runtime::SessionConfig;
use hmd2_infer::session::DenoiserSession;
use hmd2_infer::tracker::{HeadSample, Tracker, TrackerConfig};
use hmd2_infer::{Engine, EngineOptions, ModelPackage};

fn package() -> ModelPackage {
    let dir = std::env::var_os("HMD2_BENCH_PACKAGE")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny-diffusion"));
    ModelPackage::open(&dir).expect("model package")
}

fn ramp(n: usize, k: f32) -> Vec<f32> {
    (0..n).map(|i| ((i as f32) * k).sin()).collect()
}

fn benches(c: &mut Criterion) {
    let p = package();
    let (t, f, pc) = (p.window(), p.motion_dim(), p.pc_dim());
    let head = ramp(t * 18, 0.37);
    let pcf = ramp(t * pc, 0.11);
    for graph in ["denoiser", "denoiser_int8"] {
        if graph == "denoiser_int8" && !p.has_int8() {
            continue;
        }
        let mut d = DenoiserSession::new(&p, graph, 1, &SessionConfig::default()).unwrap();
        d.set_conditions(&head, (pc > 0).then_some(pcf.as_slice()), true, None, false).unwrap();
        let x = ramp(t * f, 0.05);
        let mut y = vec![0.0; t * f];
        c.bench_function(&format!("{graph} step (T={t})"), |b| b.iter(|| d.step(&x, 500.0, &mut y).unwrap()));
    }
    let mut e = Engine::new(p.clone(), &EngineOptions::default()).unwrap();
    let known = ramp(t * f, 0.03);
    let mut out = vec![0.0; t * f];
    let mut rngs = sample_rngs(0, 1);
    let steps = e.steps();
    c.bench_function(&format!("window ({steps} steps, T={t}, h=10)"), |b| {
        b.iter(|| {
            let cond = WindowConditions { head: &head, pc: (pc > 0).then_some(pcf.as_slice()), image: None };
            e.run_window(&cond, Some((&known, t.saturating_sub(10))), &mut rngs, &mut out).unwrap()
        })
    });
    let n = 20_000;
    let side = hmd2_voxel::synthetic::building_side_m(n);
    let poses = hmd2_voxel::synthetic::walk(side, 36_000, 1);
    let mut tracker = Tracker::new(
        Engine::new(p, &EngineOptions::default()).unwrap(),
        TrackerConfig { latency: Some(10), ..Default::default() },
    )
    .unwrap();
    tracker.add_points(&hmd2_voxel::synthetic::building(n, 1));
    #[allow(non_snake_case)]
    let T_head_device: Iso3 = TrackerConfig::default().T_device_head.inverse();
    let mut i = 0usize;
    let mut sink = Vec::new();
    c.bench_function("tracker push (h=10, mean over pushes)", |b| {
        b.iter(|| {
            let pose = poses[i % poses.len()];
            tracker.push(HeadSample::new(i as f64 / 60.0, pose * T_head_device)).unwrap();
            tracker.drain_into(&mut sink);
            sink.clear();
            i += 1;
        })
    });
}

criterion_group!(infer, benches);
criterion_main!(infer);
