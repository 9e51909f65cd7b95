//! The standing-mannequin baseline: one fixed standing pose hung below the measured head, facing
//! its yaw. A model that cannot beat it has learned nothing the head did not already say.
//!
//! - **Pose** ([`StandingPose::from_sequences`]): the mean local rotation of every joint over the
//!   *upright* frames (the head moves like standing or walking,
//!   [`hmd2_infer::stature::upright_frames`], the same rule the stature estimate uses) whose head
//!   is within 10 cm of the sequence's 90th-percentile upright head height (sitting still moves
//!   like standing too) of training sequences. The root's rotation is taken relative to the head's yaw
//!   (`Rz(−yaw_head) · R_root`), so the pose faces wherever the head faces. Quaternions are
//!   averaged by summing them sign-aligned to the first and normalising (the chordal mean).
//! - **Skeleton**: the same rule as the models under each protocol (`paper`: the ground truth's
//!   offsets; `wearer-unknown`: the package's mean offsets scaled to the engine's stature
//!   estimate, [`hmd2_infer::stature::resolve`]).
//! - **Per frame**: root rotation `Rz(yaw_head) · R_root_mean`, the other joints' mean rotations,
//!   FK and [`hmd2_core::kinematics::stitch_to_head`]: the head joint is at the measured head,
//!   with its rotation.
//!
//! Units: metres, radians; world Z up.

use std::time::Instant;

use hmd2_core::features::yaw;
use hmd2_core::glam::{Quat, Vec3};
use hmd2_core::kinematics::{forward_kinematics_into, stitch_to_head};
use hmd2_core::{Iso3, Motion, Skeleton};
use hmd2_infer::stature::{self, StatureConfig};
use hmd2_infer::MotionEncoder;

use crate::error::{EvalError, Result};
use crate::run::{sequence_stats, ModelRun, Protocol, RunSettings, SeqStats};
use crate::sequences::EvalSequence;
use crate::Progress;

/// The name of the baseline's rows in a report.
pub const NAME: &str = "standing-mannequin";

/// A mean standing pose: one local rotation per joint, the root's relative to the head's yaw.
#[derive(Debug, Clone, PartialEq)]
pub struct StandingPose {
    /// Local rotations (root: relative to the head's yaw).
    pub local_rotations: Vec<Quat>,
    /// Upright frames averaged.
    pub frames: usize,
}

impl StandingPose {
    /// The mean pose over the upright frames of `seqs` (see the module docs).
    pub fn from_sequences(seqs: &[EvalSequence]) -> Result<Self> {
        let j = seqs.first().map_or(0, |s| s.gt.joints());
        let mut sum = vec![[0.0f64; 4]; j];
        let mut first: Vec<Option<Quat>> = vec![None; j];
        let mut frames = 0;
        let config = StatureConfig::default();
        for s in seqs {
            if s.gt.joints() != j {
                return Err(EvalError::InvalidOption {
                    option: "mannequin training sequences",
                    detail: format!("{} has {} joints, the first {j}", s.name, s.gt.joints()),
                });
            }
            let up = stature::upright_frames(&s.T_world_head, &config);
            // Standing tall: within 10 cm of the sequence's 90th-percentile upright head height
            // (sitting still also moves like standing).
            let heights: Vec<f32> =
                up.iter().zip(&s.T_world_head).filter(|(u, _)| **u).map(|(_, h)| h.translation.z).collect();
            let tall = hmd2_core::metrics::percentile(&heights, 90.0) - 0.10;
            for (f, up) in up.into_iter().enumerate() {
                if !up || f >= s.gt.frames() || s.T_world_head[f].translation.z < tall {
                    continue;
                }
                let r = s.gt.frame_rotations(f);
                for k in 0..j {
                    let q = if k == 0 { Quat::from_rotation_z(-yaw(s.T_world_head[f].rotation)) * r[0] } else { r[k] };
                    let q0 = *first[k].get_or_insert(q);
                    let q = if q.dot(q0) < 0.0 { -q } else { q };
                    for (a, b) in sum[k].iter_mut().zip(q.to_array()) {
                        *a += b as f64;
                    }
                }
                frames += 1;
            }
        }
        if frames == 0 {
            return Err(EvalError::InvalidOption {
                option: "mannequin training sequences",
                detail: "no upright frame to average".into(),
            });
        }
        let local_rotations = sum
            .iter()
            .map(|v| Quat::from_xyzw(v[0] as f32, v[1] as f32, v[2] as f32, v[3] as f32).normalize())
            .collect();
        Ok(Self { local_rotations, frames })
    }

    /// The mannequin's body for a head trajectory with these bone offsets: a motion whose head
    /// joint is at each measured head (see the module docs).
    #[allow(non_snake_case)]
    pub fn body(&self, skeleton: &Skeleton, offsets: &[Vec3], T_world_head: &[Iso3]) -> Result<Motion> {
        let j = skeleton.len();
        let bad = |source| EvalError::Metric { what: "the standing mannequin".into(), source };
        let (mut rots, mut roots) =
            (Vec::with_capacity(T_world_head.len() * j), Vec::with_capacity(T_world_head.len()));
        let mut globals = vec![Iso3::IDENTITY; j];
        for h in T_world_head {
            let mut locals = self.local_rotations.clone();
            locals[0] = (Quat::from_rotation_z(yaw(h.rotation)) * locals[0]).normalize();
            forward_kinematics_into(skeleton, offsets, &locals, Vec3::ZERO, &mut globals).map_err(bad)?;
            stitch_to_head(skeleton, offsets, &mut locals, &mut globals, h).map_err(bad)?;
            roots.push(globals[0].translation - offsets[0]);
            rots.extend_from_slice(&locals);
        }
        Motion::new(skeleton.clone(), offsets.to_vec(), hmd2_core::ENGINE_FPS, rots, roots).map_err(bad)
    }
}

/// Runs the mannequin over `seqs` with the skeleton rule of `protocol`; `skeleton` is the
/// models' (its mean offsets are scaled under `wearer-unknown`).
pub fn run(
    pose: &StandingPose,
    skeleton: &Skeleton,
    protocol: Protocol,
    seqs: &[EvalSequence],
    encoder: &mut Option<MotionEncoder>,
    progress: &mut dyn Progress,
) -> Result<ModelRun> {
    let t0 = Instant::now();
    let (mut stats, mut feats, mut statures) = (Vec::new(), Vec::new(), Vec::new());
    for seq in seqs {
        let points = (!seq.points.is_empty()).then_some(seq.points.as_slice());
        let (offsets, est) = stature::resolve(skeleton, protocol.offsets(seq), None, &seq.T_world_head, points)
            .map_err(|source| EvalError::Model { path: NAME.into(), source })?;
        let m = pose.body(skeleton, &offsets, &seq.T_world_head)?;
        let stature_error_cm = 100.0 * (est.stature_m - seq.gt_stature_m).abs();
        stats.push(SeqStats { stature_error_cm, ..sequence_stats(seq, &m.global_positions())? });
        statures.push(est);
        if let Some(e) = encoder.as_mut() {
            let f = e
                .features(&m.local_rotations, m.joints(), &seq.T_world_head)
                .map_err(|source| EvalError::Features { what: format!("the mannequin on {}", seq.name), source })?;
            feats.extend(f);
        }
        progress.advance();
    }
    let frames: usize = seqs.iter().map(|s| s.T_world_head.len()).sum();
    Ok(ModelRun {
        name: NAME.into(),
        settings: RunSettings {
            kind: "baseline".into(),
            samples: 1,
            mean_of_samples: false,
            latency: 0,
            steps: 0,
            guidance: 1.0,
            temperature: 0.0,
            floor_contact: false,
            floor_estimate_error_cm: None,
        },
        stats: vec![stats],
        features: vec![feats],
        ms_per_frame: t0.elapsed().as_secs_f64() * 1e3 / frames.max(1) as f64,
        ms_per_denoiser_call: 0.0,
        seconds: t0.elapsed().as_secs_f64(),
        statures,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mannequin_hangs_below_the_head_facing_its_yaw() {
        let sk = Skeleton::xsens23();
        let offsets = sk.rest_offsets();
        let mut rots = vec![Quat::IDENTITY; sk.len()];
        rots[0] = Quat::from_rotation_z(0.3);
        rots[2] = Quat::from_rotation_y(0.1);
        let pose = StandingPose { local_rotations: rots, frames: 1 };
        #[allow(non_snake_case)]
        let T_world_head: Vec<Iso3> =
            (0..5).map(|i| Iso3::new(Quat::from_rotation_z(0.5 * i as f32), Vec3::new(i as f32, 2.0, 1.6))).collect();
        let m = pose.body(&sk, &offsets, &T_world_head).unwrap();
        let g = m.global_transforms();
        let (j, h) = (sk.len(), sk.head());
        for (f, head) in T_world_head.iter().enumerate() {
            assert!((g[f * j + h].translation - head.translation).length() < 1e-4, "frame {f}");
            assert!(hmd2_core::rotation::angle_between_rad(g[f * j + h].rotation, head.rotation) < 1e-3);
            // The pelvis faces the head's yaw (+ the pose's own 0.3 rad) and hangs below the head.
            let fwd = g[f * j].rotation * Vec3::X;
            let expect = 0.5 * f as f32 + 0.3;
            assert!((fwd.y.atan2(fwd.x) - expect).sin().abs() < 1e-3, "frame {f}");
            assert!(g[f * j].translation.z < head.translation.z - 0.4);
        }
    }
}
