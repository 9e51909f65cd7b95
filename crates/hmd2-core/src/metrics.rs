//! The paper's metrics (docs/design.md §2.7). Positions are global joint positions after stitching,
//! metres in, **centimetres** out. Motions are frame-major slices: `frames × joints`.
//!
//! - [`mpjpe_cm`]: mean over frames and the given joints of ‖p̂ − p‖.
//! - [`top5_cm`]: per sequence the 95th percentile of the per-frame error (linear interpolation,
//!   numpy's default), then the mean over sequences (supplementary §3.5).
//! - [`floor_penetration_cm`]: per frame, how far the lowest foot joint is below the floor
//!   (0 if above), averaged over frames.
//! - [`foot_sliding_cm_s`]: mean horizontal speed (cm/s) of predicted foot joints over the
//!   (frame, foot) pairs where the **ground truth** foot is in contact: its height within
//!   [`FootContact::height_m`] of the floor and its GT speed below [`FootContact::speed_m_s`].

use glam::Vec3;

use crate::error::{Error, ErrorKind, Result};

fn check(pred: &[Vec3], gt: &[Vec3], joints: usize) -> Result<usize> {
    if joints == 0 || pred.len() != gt.len() || !pred.len().is_multiple_of(joints) {
        return Err(Error::invalid(
            "metrics",
            ErrorKind::Shape,
            format!("prediction has {} positions, ground truth {}, joints {joints}", pred.len(), gt.len()),
        ));
    }
    Ok(pred.len() / joints)
}

/// Per-frame mean error (cm) over `subset` (all joints when `None`).
pub fn per_frame_error_cm(pred: &[Vec3], gt: &[Vec3], joints: usize, subset: Option<&[usize]>) -> Result<Vec<f32>> {
    let frames = check(pred, gt, joints)?;
    let all: Vec<usize> = (0..joints).collect();
    let subset = subset.unwrap_or(&all);
    if subset.is_empty() || subset.iter().any(|&j| j >= joints) {
        return Err(Error::invalid(
            "metrics",
            ErrorKind::Shape,
            format!("joint subset {subset:?} for {joints} joints"),
        ));
    }
    Ok((0..frames)
        .map(|f| {
            let s: f32 = subset.iter().map(|&j| (pred[f * joints + j] - gt[f * joints + j]).length()).sum();
            100.0 * s / subset.len() as f32
        })
        .collect())
}

/// Mean per-joint position error (cm) over `subset` (MPJPE with `None`; Hand/Upper/Lower PE with
/// the skeleton's groups).
pub fn mpjpe_cm(pred: &[Vec3], gt: &[Vec3], joints: usize, subset: Option<&[usize]>) -> Result<f32> {
    let e = per_frame_error_cm(pred, gt, joints, subset)?;
    Ok(mean(&e))
}

fn mean(v: &[f32]) -> f32 {
    if v.is_empty() {
        0.0
    } else {
        (v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64) as f32
    }
}

/// The `q`-th percentile (0–100) with linear interpolation between order statistics (numpy's
/// default). Empty input gives 0.
pub fn percentile(values: &[f32], q: f32) -> f32 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    v.sort_by(f32::total_cmp);
    let pos = (q / 100.0).clamp(0.0, 1.0) * (v.len() - 1) as f32;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    v[lo] + (v[hi] - v[lo]) * (pos - lo as f32)
}

/// Top-5 % error: the mean over sequences of each sequence's 95th-percentile per-frame error.
pub fn top5_cm(per_sequence_frame_errors: &[Vec<f32>]) -> f32 {
    let p: Vec<f32> = per_sequence_frame_errors.iter().map(|e| percentile(e, 95.0)).collect();
    mean(&p)
}

/// Mean over frames of `max(0, floor_z − min_feet z)`, cm.
pub fn floor_penetration_cm(pred: &[Vec3], joints: usize, feet: &[usize], floor_z: f32) -> Result<f32> {
    check(pred, pred, joints)?;
    if feet.is_empty() || feet.iter().any(|&j| j >= joints) {
        return Err(Error::invalid("metrics", ErrorKind::Shape, format!("foot joints {feet:?} for {joints} joints")));
    }
    let frames = pred.len() / joints;
    let pen: Vec<f32> = (0..frames)
        .map(|f| {
            let low = feet.iter().map(|&j| pred[f * joints + j].z).fold(f32::INFINITY, f32::min);
            100.0 * (floor_z - low).max(0.0)
        })
        .collect();
    Ok(mean(&pen))
}

/// Contact thresholds for foot sliding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootContact {
    /// A GT foot joint closer than this to the floor may be in contact (m).
    pub height_m: f32,
    /// … and slower than this (GT speed, m/s).
    pub speed_m_s: f32,
}

impl Default for FootContact {
    /// 5 cm and 0.2 m/s: a planted foot in 60 Hz mocap stays well inside both.
    fn default() -> Self {
        Self { height_m: 0.05, speed_m_s: 0.2 }
    }
}

/// Mean horizontal speed (cm/s) of the predicted feet while the GT feet are in contact.
/// Returns 0 when no frame is in contact.
pub fn foot_sliding_cm_s(
    pred: &[Vec3],
    gt: &[Vec3],
    joints: usize,
    feet: &[usize],
    floor_z: f32,
    fps: f32,
    contact: FootContact,
) -> Result<f32> {
    let frames = check(pred, gt, joints)?;
    let mut speeds = Vec::new();
    for f in 1..frames {
        for &j in feet {
            let (g0, g1) = (gt[(f - 1) * joints + j], gt[f * joints + j]);
            let in_contact = g1.z - floor_z < contact.height_m && (g1 - g0).length() * fps < contact.speed_m_s;
            if in_contact {
                let d = pred[f * joints + j] - pred[(f - 1) * joints + j];
                speeds.push(100.0 * d.truncate().length() * fps);
            }
        }
    }
    Ok(mean(&speeds))
}

/// Fréchet distance between two feature sets (rows of `dim` values):
/// `‖μ₁ − μ₂‖² + Tr(Σ₁ + Σ₂ − 2 (Σ₁ Σ₂)^{1/2})`, with `Tr((Σ₁Σ₂)^{1/2})` computed as the sum of
/// square roots of the eigenvalues of the symmetric `Σ₁^{1/2} Σ₂ Σ₁^{1/2}` (negative round-off
/// clamped to 0). Covariances use the unbiased estimator (n − 1).
pub fn frechet_distance(a: &[f32], b: &[f32], dim: usize) -> Result<f64> {
    use nalgebra::{DMatrix, DVector};
    let stats = |x: &[f32]| -> Result<(DVector<f64>, DMatrix<f64>)> {
        if dim == 0 || !x.len().is_multiple_of(dim) || x.len() / dim < 2 {
            return Err(Error::invalid(
                "FID",
                ErrorKind::Shape,
                format!("{} values is not ≥ 2 rows of {dim}", x.len()),
            ));
        }
        let n = x.len() / dim;
        let m = DMatrix::from_row_slice(n, dim, &x.iter().map(|&v| v as f64).collect::<Vec<_>>());
        let mu = m.row_mean().transpose();
        let mut c = m.clone();
        for mut row in c.row_iter_mut() {
            row -= mu.transpose();
        }
        Ok((mu, (c.transpose() * c) / (n as f64 - 1.0)))
    };
    let (m1, s1) = stats(a)?;
    let (m2, s2) = stats(b)?;
    let e1 = s1.clone().symmetric_eigen();
    let sqrt1 = &e1.eigenvectors
        * DMatrix::from_diagonal(&e1.eigenvalues.map(|v| v.max(0.0).sqrt()))
        * e1.eigenvectors.transpose();
    let mid = &sqrt1 * &s2 * &sqrt1;
    let mid = (&mid + mid.transpose()) * 0.5;
    let tr_sqrt: f64 = mid.symmetric_eigen().eigenvalues.iter().map(|v| v.max(0.0).sqrt()).sum();
    Ok((m1 - m2).norm_squared() + s1.trace() + s2.trace() - 2.0 * tr_sqrt)
}

/// Diversity: the mean L2 distance between `pairs` pairs of distinct rows drawn with a fixed
/// linear-congruential sequence from `seed` (EDGE / Bailando style; deterministic).
pub fn diversity(features: &[f32], dim: usize, pairs: usize, seed: u64) -> Result<f64> {
    if dim == 0 || !features.len().is_multiple_of(dim) || features.len() / dim < 2 {
        return Err(Error::invalid(
            "diversity",
            ErrorKind::Shape,
            format!("{} values is not ≥ 2 rows of {dim}", features.len()),
        ));
    }
    let n = features.len() / dim;
    let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 33) as usize % n
    };
    let mut total = 0.0;
    for _ in 0..pairs.max(1) {
        let i = next();
        let mut j = next();
        if j == i {
            j = (i + 1) % n;
        }
        let d: f64 = (0..dim).map(|k| (features[i * dim + k] - features[j * dim + k]) as f64).map(|x| x * x).sum();
        total += d.sqrt();
    }
    Ok(total / pairs.max(1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_offset_gives_known_mpjpe() {
        let gt = vec![Vec3::ZERO; 6];
        let mut pred = gt.clone();
        // Joint 0 off by 3 cm, joint 1 off by 4 cm in two frames of 3 joints → mean (3+4+0)/3.
        for f in 0..2 {
            pred[f * 3] = Vec3::new(0.03, 0.0, 0.0);
            pred[f * 3 + 1] = Vec3::new(0.0, 0.0, 0.04);
        }
        assert!((mpjpe_cm(&pred, &gt, 3, None).unwrap() - 7.0 / 3.0).abs() < 1e-5);
        assert!((mpjpe_cm(&pred, &gt, 3, Some(&[1])).unwrap() - 4.0).abs() < 1e-5);
    }

    #[test]
    fn percentile_like_numpy() {
        // numpy.percentile([1,2,3,4,5], 95) = 4.8
        assert!((percentile(&[5.0, 1.0, 3.0, 2.0, 4.0], 95.0) - 4.8).abs() < 1e-6);
        // Two sequences: p95 of [0..=100] is 95, of [10] is 10 → mean 52.5.
        let a: Vec<f32> = (0..=100).map(|x| x as f32).collect();
        assert!((top5_cm(&[a, vec![10.0]]) - 52.5).abs() < 1e-4);
    }

    #[test]
    fn fid_of_identical_sets_is_zero_and_of_shifted_sets_is_the_shift() {
        let a: Vec<f32> = (0..200).map(|i| ((i * 37 % 101) as f32 * 0.1).sin()).collect();
        assert!(frechet_distance(&a, &a, 4).unwrap().abs() < 1e-9);
        // Shifting every row by (1, 0, 0, 0) keeps the covariance: FID = 1.
        let b: Vec<f32> = a.iter().enumerate().map(|(i, v)| if i % 4 == 0 { v + 1.0 } else { *v }).collect();
        assert!((frechet_distance(&a, &b, 4).unwrap() - 1.0).abs() < 1e-6);
        // 1-D: N(0, σ²) vs N(0, (2σ)²) gives (σ − 2σ)² = σ².
        let x: Vec<f32> = (0..1000).map(|i| if i % 2 == 0 { 1.0 } else { -1.0 }).collect();
        let y: Vec<f32> = x.iter().map(|v| 2.0 * v).collect();
        let s2 = 1000.0 / 999.0;
        assert!((frechet_distance(&x, &y, 1).unwrap() - s2).abs() < 1e-9);
    }

    #[test]
    fn diversity_of_two_points_is_their_distance() {
        let f = [0.0, 0.0, 3.0, 4.0];
        assert!((diversity(&f, 2, 10, 1).unwrap() - 5.0).abs() < 1e-12);
        assert!(diversity(&[1.0, 2.0], 2, 10, 1).is_err());
    }

    #[test]
    fn floor_penetration_hand_computed() {
        // One foot joint, floor at 0: frames at z = −0.02, +0.05 → (2 + 0) / 2 = 1 cm.
        let pred = vec![Vec3::new(0.0, 0.0, -0.02), Vec3::new(0.0, 0.0, 0.05)];
        assert!((floor_penetration_cm(&pred, 1, &[0], 0.0).unwrap() - 1.0).abs() < 1e-5);
    }

    #[test]
    fn still_foot_has_zero_sliding_moving_foot_has_its_speed() {
        let gt = vec![Vec3::new(0.0, 0.0, 0.01); 10];
        assert_eq!(foot_sliding_cm_s(&gt, &gt, 1, &[0], 0.0, 60.0, FootContact::default()).unwrap(), 0.0);
        // Prediction moves 1 mm per frame horizontally at 60 Hz → 6 cm/s.
        let pred: Vec<Vec3> = (0..10).map(|i| Vec3::new(0.001 * i as f32, 0.0, 0.01)).collect();
        let s = foot_sliding_cm_s(&pred, &gt, 1, &[0], 0.0, 60.0, FootContact::default()).unwrap();
        assert!((s - 6.0).abs() < 1e-3, "{s}");
    }
}
