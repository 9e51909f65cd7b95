//! Golden parity: the engine's schedule, denoiser call, PC encoder and a whole seeded DDIM run
//! against the PyTorch outputs stored in the tiny packages (tolerance from the manifest).

mod common;

use common::data;
use hmd2_infer::npy::read_npy_f32;
use hmd2_infer::package::ModelPackage;
use hmd2_infer::runtime::SessionConfig;
use hmd2_infer::schedule::{cosine_alphas_cumprod, ddim_timesteps, DdimSchedule};
use hmd2_infer::session::{DenoiserSession, PcEncoderSession, RegressorSession};

fn golden(p: &ModelPackage, name: &str) -> Vec<f32> {
    read_npy_f32(&p.golden_path(name).unwrap_or_else(|| panic!("no golden {name}"))).unwrap().1
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

fn tol(p: &ModelPackage) -> f32 {
    p.manifest.golden.as_ref().unwrap().tolerance as f32
}

#[test]
fn schedule_matches_the_manifest_and_python() {
    let p = ModelPackage::open(&data("tiny-diffusion")).unwrap();
    let s = p.manifest.schedule.as_ref().unwrap();
    let ours = cosine_alphas_cumprod(s.train_steps, s.s);
    for (a, b) in ours.iter().zip(&s.alphas_cumprod) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
    assert_eq!(ddim_timesteps(s.train_steps, 4).unwrap(), vec![99, 66, 33, 0]);
}

#[test]
fn one_denoiser_call_matches_pytorch() {
    let p = ModelPackage::open(&data("tiny-diffusion")).unwrap();
    let mut d = DenoiserSession::new(&p, "denoiser", 1, &SessionConfig::default()).unwrap();
    d.set_conditions_batched(&golden(&p, "head"), Some(&golden(&p, "pc")), &golden(&p, "pc_keep")).unwrap();
    let x_t = golden(&p, "x_t");
    let t = golden(&p, "t")[0];
    let mut x0 = vec![0.0; x_t.len()];
    d.step(&x_t, t, &mut x0).unwrap();
    let err = max_abs_diff(&x0, &golden(&p, "x0"));
    assert!(err < tol(&p), "max |Δ| = {err}");
    // Same again (bound tensors reused), and with the single-row condition path.
    d.set_conditions(&golden(&p, "head"), Some(&golden(&p, "pc")), true, None, false).unwrap();
    let mut again = vec![0.0; x_t.len()];
    d.step(&x_t, t, &mut again).unwrap();
    assert_eq!(x0, again);
}

#[test]
fn batched_denoiser_rows_equal_single_rows() {
    let p = ModelPackage::open(&data("tiny-diffusion")).unwrap();
    let mut d = DenoiserSession::new(&p, "denoiser", 3, &SessionConfig::default()).unwrap();
    d.set_conditions(&golden(&p, "head"), Some(&golden(&p, "pc")), true, None, false).unwrap();
    let x_t = golden(&p, "x_t");
    let x3: Vec<f32> = x_t.iter().copied().cycle().take(3 * x_t.len()).collect();
    let mut y = vec![0.0; x3.len()];
    d.step(&x3, golden(&p, "t")[0], &mut y).unwrap();
    for row in y.chunks(x_t.len()) {
        assert!(max_abs_diff(row, &golden(&p, "x0")) < tol(&p));
    }
}

#[test]
fn pc_encoder_matches_pytorch() {
    let p = ModelPackage::open(&data("tiny-diffusion")).unwrap();
    let mut e = PcEncoderSession::new(&p, &SessionConfig::default()).unwrap();
    let mut out = Vec::new();
    e.encode_into(&golden(&p, "voxels"), &mut out).unwrap();
    let err = max_abs_diff(&out, &golden(&p, "pc_feature_of_voxels"));
    assert!(err < tol(&p), "max |Δ| = {err}");
}

#[test]
fn whole_ddim_run_matches_pytorch_sampler() {
    let p = ModelPackage::open(&data("tiny-diffusion")).unwrap();
    let g = p.manifest.golden.as_ref().unwrap().ddim.clone().unwrap();
    let sched = DdimSchedule::new(&p.manifest.schedule.as_ref().unwrap().alphas_cumprod, g.steps, g.eta).unwrap();
    let mut d = DenoiserSession::new(&p, "denoiser", 1, &SessionConfig::default()).unwrap();
    d.set_conditions_batched(&golden(&p, "head"), Some(&golden(&p, "pc")), &golden(&p, "pc_keep")).unwrap();
    let mut x = golden(&p, "ddim_init_noise");
    let mut x0 = vec![0.0; x.len()];
    for i in 0..sched.len() {
        d.step(&x.clone(), sched.step_coefficients(i).t as f32, &mut x0).unwrap();
        sched.step(i, &mut x, &x0, None);
    }
    let err = max_abs_diff(&x, &golden(&p, "ddim_sample"));
    assert!(err < tol(&p), "max |Δ| = {err}");
}

#[test]
fn regressor_matches_pytorch() {
    let p = ModelPackage::open(&data("tiny-regressor")).unwrap();
    let mut r = RegressorSession::new(&p, &SessionConfig::default()).unwrap();
    let mut out = Vec::new();
    r.run_into(&golden(&p, "head"), p.window(), &mut out).unwrap();
    let err = max_abs_diff(&out, &golden(&p, "regressor_motion"));
    assert!(err < tol(&p), "max |Δ| = {err}");
}

#[test]
fn int8_denoiser_is_close_to_fp32() {
    let p = ModelPackage::open(&data("tiny-diffusion")).unwrap();
    assert!(p.has_int8(), "the tiny package ships denoiser_int8.onnx");
    let mut d = DenoiserSession::new(&p, "denoiser_int8", 1, &SessionConfig::default()).unwrap();
    d.set_conditions_batched(&golden(&p, "head"), Some(&golden(&p, "pc")), &golden(&p, "pc_keep")).unwrap();
    let x_t = golden(&p, "x_t");
    let mut x0 = vec![0.0; x_t.len()];
    d.step(&x_t, golden(&p, "t")[0], &mut x0).unwrap();
    let want = golden(&p, "x0");
    let num: f32 = x0.iter().zip(&want).map(|(a, b)| (a - b).powi(2)).sum();
    let den: f32 = want.iter().map(|b| b * b).sum();
    let rel = (num / den).sqrt();
    eprintln!("int8 vs fp32 golden: relative RMS {rel}");
    assert!(rel < 0.05, "relative RMS {rel}");
}
