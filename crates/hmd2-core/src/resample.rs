//! Resampling to a fixed rate (60 Hz in hmd2): positions linearly, rotations by slerp.
//!
//! Output times are `t₀ + k / fps` for every `k` with `t₀ + k / fps ≤ t_last` (seconds), so
//! nothing is extrapolated. Inputs must have strictly increasing timestamps.

use glam::{Quat, Vec3};

use crate::error::{Error, ErrorKind, Result};
use crate::transform::Iso3;

/// Where an output sample falls in the input: between `index` and `index + 1`, at fraction `alpha`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplePoint {
    /// The output sample's time (s, on the input's clock).
    pub time_s: f64,
    /// The first of the two input samples it lies between (the last pair at the end).
    pub index: usize,
    /// Fraction of the way from input `index` to `index + 1`, in [0, 1].
    pub alpha: f32,
}

/// Sample points at `fps` over `times_s` (strictly increasing, seconds).
pub fn sample_points(times_s: &[f64], fps: f64) -> Result<Vec<SamplePoint>> {
    if times_s.is_empty() {
        return Err(Error::invalid("resampling", ErrorKind::Empty, "no input samples"));
    }
    if !(fps.is_finite() && fps > 0.0) {
        return Err(Error::invalid("resampling", ErrorKind::NotFinite, format!("fps {fps} is not positive")));
    }
    for (i, w) in times_s.windows(2).enumerate() {
        if w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater) {
            return Err(Error::invalid(
                "resampling",
                ErrorKind::NonMonotonic,
                format!("timestamp {} ({} s) is not after {} ({} s)", i + 1, w[1], i, w[0]),
            ));
        }
    }
    let t0 = times_s[0];
    let last = *times_s.last().unwrap_or(&t0);
    // Small tolerance so a clip sampled exactly at the target rate keeps its last frame.
    let n = ((last - t0) * fps + 1e-6).floor() as usize + 1;
    let mut out = Vec::with_capacity(n);
    let mut i = 0;
    for k in 0..n {
        let t = t0 + k as f64 / fps;
        while i + 1 < times_s.len() && times_s[i + 1] <= t {
            i += 1;
        }
        let (index, alpha) = if i + 1 < times_s.len() {
            (i, ((t - times_s[i]) / (times_s[i + 1] - times_s[i])) as f32)
        } else {
            (i.saturating_sub(1).min(i), if i == 0 { 0.0 } else { 1.0 })
        };
        out.push(SamplePoint { time_s: t, index, alpha: alpha.clamp(0.0, 1.0) });
    }
    Ok(out)
}

fn at<T: Copy>(v: &[T], sp: &SamplePoint) -> (T, T) {
    let a = v[sp.index];
    let b = v[(sp.index + 1).min(v.len() - 1)];
    (a, b)
}

/// Linear interpolation of positions at the sample points.
pub fn lerp_positions(values: &[Vec3], points: &[SamplePoint]) -> Vec<Vec3> {
    points
        .iter()
        .map(|sp| {
            let (a, b) = at(values, sp);
            a.lerp(b, sp.alpha)
        })
        .collect()
}

/// Slerp (shortest arc) of rotations at the sample points.
pub fn slerp_rotations(values: &[Quat], points: &[SamplePoint]) -> Vec<Quat> {
    points
        .iter()
        .map(|sp| {
            let (a, b) = at(values, sp);
            slerp_shortest(a, b, sp.alpha)
        })
        .collect()
}

/// Slerp along the shorter arc (q and −q are the same rotation).
pub fn slerp_shortest(a: Quat, b: Quat, t: f32) -> Quat {
    let b = if a.dot(b) < 0.0 { -b } else { b };
    a.slerp(b, t).normalize()
}

/// Resamples a pose trajectory to `fps`; returns the output times (s) and poses.
///
/// Positions are interpolated linearly, rotations by the shortest slerp; the output starts at the
/// first input time and stops at the last sample that lies inside the input.
///
/// ```
/// use hmd2_core::glam::Vec3;
/// use hmd2_core::resample::resample_poses;
/// use hmd2_core::Iso3;
///
/// // 0.1 s at 1 kHz of a head moving at 1 m/s along +X, to 60 Hz.
/// let times: Vec<f64> = (0..=100).map(|i| i as f64 * 1e-3).collect();
/// let poses: Vec<Iso3> = times.iter().map(|&t| Iso3::from_translation(Vec3::new(t as f32, 0.0, 1.6))).collect();
/// let (t60, p60) = resample_poses(&times, &poses, 60.0)?;
/// assert_eq!(t60.len(), 7); // 0, 1/60, …, 6/60 s
/// assert!((p60[3].translation.x - 0.05).abs() < 1e-6);
/// // Timestamps must increase: a repeated one is an error, not a division by zero.
/// assert!(resample_poses(&[0.0, 0.0], &poses[..2], 60.0).is_err());
/// # Ok::<(), hmd2_core::Error>(())
/// ```
pub fn resample_poses(times_s: &[f64], poses: &[Iso3], fps: f64) -> Result<(Vec<f64>, Vec<Iso3>)> {
    if times_s.len() != poses.len() {
        return Err(Error::invalid(
            "resampling",
            ErrorKind::Shape,
            format!("{} times, {} poses", times_s.len(), poses.len()),
        ));
    }
    let sp = sample_points(times_s, fps)?;
    let out = sp
        .iter()
        .map(|p| {
            let (a, b) = at(poses, p);
            Iso3::new(slerp_shortest(a.rotation, b.rotation, p.alpha), a.translation.lerp(b.translation, p.alpha))
        })
        .collect();
    Ok((sp.iter().map(|p| p.time_s).collect(), out))
}

/// Resamples a motion stored frame-major (`frames × joints` local rotations plus one root
/// translation per frame) recorded at `fps_in` to `fps_out`.
pub fn resample_motion(
    local_rotations: &[Quat],
    root_translations: &[Vec3],
    joints: usize,
    fps_in: f64,
    fps_out: f64,
) -> Result<(Vec<Quat>, Vec<Vec3>)> {
    let frames = root_translations.len();
    if joints == 0 || local_rotations.len() != frames * joints {
        return Err(Error::invalid(
            "motion resampling",
            ErrorKind::Shape,
            format!("{} rotations for {frames} frames × {joints} joints", local_rotations.len()),
        ));
    }
    let times: Vec<f64> = (0..frames).map(|i| i as f64 / fps_in).collect();
    let sp = sample_points(&times, fps_out)?;
    let mut rots = Vec::with_capacity(sp.len() * joints);
    for p in &sp {
        let b = (p.index + 1).min(frames - 1);
        for j in 0..joints {
            rots.push(slerp_shortest(local_rotations[p.index * joints + j], local_rotations[b * joints + j], p.alpha));
        }
    }
    Ok((rots, lerp_positions(root_translations, &sp)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thirty_to_sixty_hz() {
        let times: Vec<f64> = (0..4).map(|i| i as f64 / 30.0).collect();
        let pos: Vec<Vec3> = (0..4).map(|i| Vec3::new(i as f32, 0.0, 0.0)).collect();
        let sp = sample_points(&times, 60.0).unwrap();
        assert_eq!(sp.len(), 7);
        let out = lerp_positions(&pos, &sp);
        for (k, p) in out.iter().enumerate() {
            assert!((p.x - k as f32 * 0.5).abs() < 1e-5, "{k}: {p}");
        }
    }

    #[test]
    fn slerp_takes_short_arc_and_midpoint() {
        let a = Quat::from_rotation_z(0.0);
        let b = -Quat::from_rotation_z(1.0); // same rotation as +Rz(1), opposite sign
        let m = slerp_shortest(a, b, 0.5);
        assert!(crate::rotation::angle_between_rad(m, Quat::from_rotation_z(0.5)) < 1e-4);
    }

    #[test]
    fn kilohertz_to_sixty() {
        // 1 kHz for 1 s with jitter-free stamps: 61 outputs, positions exact for a linear path.
        let times: Vec<f64> = (0..=1000).map(|i| i as f64 / 1000.0).collect();
        let poses: Vec<Iso3> = times
            .iter()
            .map(|&t| Iso3::new(Quat::from_rotation_z(t as f32), Vec3::new(t as f32, 2.0 * t as f32, 0.0)))
            .collect();
        let (t, p) = resample_poses(&times, &poses, 60.0).unwrap();
        assert_eq!(t.len(), 61);
        for (ti, pi) in t.iter().zip(&p) {
            assert!((pi.translation.x - *ti as f32).abs() < 1e-5);
            assert!(crate::rotation::angle_between_rad(pi.rotation, Quat::from_rotation_z(*ti as f32)) < 1e-3);
        }
    }

    #[test]
    fn rejects_non_monotonic() {
        let e = sample_points(&[0.0, 0.2, 0.1], 60.0).unwrap_err();
        assert_eq!(e.kind(), Some(ErrorKind::NonMonotonic));
    }
}
