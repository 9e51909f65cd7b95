//! The DDIM scheduler (DDIM, Song et al.; the training side is `hmd2_training/diffusion.py`).
//!
//! Kept apart from the denoiser session: a [`DdimSchedule`] only holds the manifest's
//! `alphas_cumprod` (ᾱ_t, t = 0..N−1), the S timesteps `round(linspace(N−1, 0, S))` (numpy's
//! round half to even) and the per-step coefficients, and updates `x_t` in place:
//!
//! ```text
//! ε̂      = (x_t − √ᾱ_t · x̂0) / √(1 − ᾱ_t)
//! σ      = η · √((1 − ᾱ_prev) / (1 − ᾱ_t)) · √(max(1 − ᾱ_t / ᾱ_prev, 0))
//! x_prev = √ᾱ_prev · x̂0 + √(max(1 − ᾱ_prev − σ², 0)) · ε̂ + σ · z,   z ~ N(0, I)
//! ```
//!
//! and at the last step `x = x̂0`. The network predicts x̂0 (EDGE); inpainting replaces x̂0 of the
//! known frames before the update (see [`crate::sampler`]).

// Without the `internals` feature some of these helpers serve only the golden tests and benches.
#![cfg_attr(not(feature = "internals"), allow(dead_code))]

use crate::error::{InferError, Result};

/// The S descending timesteps `round(linspace(N−1, 0, S))`, as numpy computes them.
pub fn ddim_timesteps(n_train: usize, steps: usize) -> Result<Vec<usize>> {
    if n_train == 0 || steps == 0 || steps > n_train {
        return Err(InferError::invalid(
            "DDIM steps",
            format!("must be in 1..={n_train} (the schedule's train_steps), got {steps}"),
        ));
    }
    if steps == 1 {
        return Ok(vec![n_train - 1]);
    }
    let start = (n_train - 1) as f64;
    let step = (0.0 - start) / (steps - 1) as f64;
    Ok((0..steps)
        .map(|i| if i + 1 == steps { 0.0 } else { start + i as f64 * step })
        .map(|v| v.round_ties_even().max(0.0) as usize)
        .collect())
}

/// Coefficients of one reverse step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepCoefficients {
    /// The timestep passed to the denoiser.
    pub t: usize,
    /// ᾱ of this timestep.
    pub alpha_t: f64,
    /// ᾱ of the next (smaller) timestep; `None` at the last step.
    pub alpha_prev: Option<f64>,
    /// The step's noise scale σ (0 with η = 0).
    pub sigma: f64,
    sqrt_a_t: f32,
    sqrt_1m_a_t: f32,
    sqrt_a_prev: f32,
    dir: f32,
}

/// A DDIM schedule with S steps and a given η.
#[derive(Debug, Clone)]
pub struct DdimSchedule {
    alphas_cumprod: Vec<f64>,
    eta: f64,
    steps: Vec<StepCoefficients>,
}

impl DdimSchedule {
    /// `alphas_cumprod` from the manifest, `steps` S ≥ 1, `eta` η ≥ 0 (0 = deterministic).
    pub fn new(alphas_cumprod: &[f64], steps: usize, eta: f64) -> Result<Self> {
        if !(eta.is_finite() && eta >= 0.0) {
            return Err(InferError::invalid("DDIM eta", format!("{eta} must be finite and ≥ 0")));
        }
        let ts = ddim_timesteps(alphas_cumprod.len(), steps)?;
        let coeffs = ts
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                let a_t = alphas_cumprod[t];
                let a_prev = ts.get(i + 1).map(|&tp| alphas_cumprod[tp]);
                let (sigma, sqrt_a_prev, dir) = match a_prev {
                    Some(ap) => {
                        let sigma = eta * ((1.0 - ap) / (1.0 - a_t)).sqrt() * (1.0 - a_t / ap).max(0.0).sqrt();
                        (sigma, ap.sqrt(), (1.0 - ap - sigma * sigma).max(0.0).sqrt())
                    }
                    None => (0.0, 1.0, 0.0),
                };
                StepCoefficients {
                    t,
                    alpha_t: a_t,
                    alpha_prev: a_prev,
                    sigma,
                    sqrt_a_t: a_t.sqrt() as f32,
                    sqrt_1m_a_t: (1.0 - a_t).sqrt() as f32,
                    sqrt_a_prev: sqrt_a_prev as f32,
                    dir: dir as f32,
                }
            })
            .collect();
        Ok(Self { alphas_cumprod: alphas_cumprod.to_vec(), eta, steps: coeffs })
    }

    /// Steps S.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// Whether there is no step (never, for a schedule made by [`Self::new`]).
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// η.
    pub fn eta(&self) -> f64 {
        self.eta
    }

    /// ᾱ_t of every training timestep.
    pub fn alphas_cumprod(&self) -> &[f64] {
        &self.alphas_cumprod
    }

    /// The timesteps, descending.
    pub fn timesteps(&self) -> Vec<usize> {
        self.steps.iter().map(|s| s.t).collect()
    }

    /// The coefficients of step `i` (0 = the noisiest).
    pub fn step_coefficients(&self, i: usize) -> &StepCoefficients {
        &self.steps[i]
    }

    /// Whether step `i` draws noise (η > 0 and not the last step).
    pub fn needs_noise(&self, i: usize) -> bool {
        self.steps[i].sigma > 0.0
    }

    /// Reverse step `i`: overwrites `x` (x_t on entry) with x_prev given the predicted `x0`; at
    /// the last step `x` becomes `x0`. `noise` (same length) is used when σ > 0.
    pub fn step(&self, i: usize, x: &mut [f32], x0: &[f32], noise: Option<&[f32]>) {
        let c = &self.steps[i];
        if c.alpha_prev.is_none() {
            x.copy_from_slice(x0);
            return;
        }
        let sigma = c.sigma as f32;
        match noise {
            Some(z) if sigma > 0.0 => {
                for ((xv, &x0v), &zv) in x.iter_mut().zip(x0).zip(z) {
                    let eps = (*xv - c.sqrt_a_t * x0v) / c.sqrt_1m_a_t;
                    *xv = c.sqrt_a_prev * x0v + c.dir * eps + sigma * zv;
                }
            }
            _ => {
                for (xv, &x0v) in x.iter_mut().zip(x0) {
                    let eps = (*xv - c.sqrt_a_t * x0v) / c.sqrt_1m_a_t;
                    *xv = c.sqrt_a_prev * x0v + c.dir * eps;
                }
            }
        }
    }
}

/// The cosine schedule ᾱ_t (Nichol & Dhariwal, betas clipped at 0.999), as the training code
/// computes it; used by tests to check a manifest's values.
pub fn cosine_alphas_cumprod(n_steps: usize, s: f64) -> Vec<f64> {
    let f = |t: f64| (((t / n_steps as f64) + s) / (1.0 + s) * std::f64::consts::FRAC_PI_2).cos().powi(2);
    let mut acc = 1.0;
    (0..n_steps)
        .map(|t| {
            let beta = (1.0 - f(t as f64 + 1.0) / f(t as f64)).min(0.999);
            acc *= 1.0 - beta;
            acc
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timesteps_match_numpy() {
        // numpy: np.round(np.linspace(99, 0, 4)) = [99, 66, 33, 0]; linspace(999, 0, 20) rounds 946.42.. etc.
        assert_eq!(ddim_timesteps(100, 4).unwrap(), vec![99, 66, 33, 0]);
        assert_eq!(ddim_timesteps(100, 1).unwrap(), vec![99]);
        assert_eq!(ddim_timesteps(10, 10).unwrap(), (0..10).rev().collect::<Vec<_>>());
        // 1000 steps, S = 5: linspace(999, 0, 5) = 999, 749.25, 499.5, 249.75, 0 → 499.5 rounds to 500 (even).
        assert_eq!(ddim_timesteps(1000, 5).unwrap(), vec![999, 749, 500, 250, 0]);
        assert!(ddim_timesteps(10, 11).is_err());
        assert!(ddim_timesteps(10, 0).is_err());
    }

    #[test]
    fn deterministic_step_recovers_x0_direction() {
        let a = cosine_alphas_cumprod(100, 0.008);
        let s = DdimSchedule::new(&a, 4, 0.0).unwrap();
        // If x_t = √ᾱ_t x0 + √(1−ᾱ_t) ε exactly, one step gives √ᾱ_prev x0 + √(1−ᾱ_prev) ε.
        let (x0, eps) = ([0.3f32, -1.0], [0.5f32, 2.0]);
        let c = *s.step_coefficients(0);
        let ap = c.alpha_prev.unwrap();
        let mut x: Vec<f32> = x0
            .iter()
            .zip(&eps)
            .map(|(a, e)| (c.alpha_t.sqrt() as f32) * a + ((1.0 - c.alpha_t).sqrt() as f32) * e)
            .collect();
        s.step(0, &mut x, &x0, None);
        for i in 0..2 {
            let want = (ap.sqrt() as f32) * x0[i] + ((1.0 - ap).sqrt() as f32) * eps[i];
            assert!((x[i] - want).abs() < 1e-5);
        }
        s.step(3, &mut x, &x0, None);
        assert_eq!(x, x0.to_vec());
    }
}
