//! The wearer's stature, estimated from what the glasses see, and the skeleton built from it
//! (docs/design.md §2.8).
//!
//! A user of the engine does not know the wearer's bone lengths. Without them the engine scales
//! the package's mean bone offsets uniformly to the wearer's stature, which it takes, in this
//! order, from
//! 1. the caller's override ([`StatureSource::Override`]: `--height M`,
//!    [`crate::OfflineInput::height_m`], [`crate::TrackerConfig::height_m`]; like OpenXR's
//!    `XR_META_body_tracking_calibration`, which takes a body height),
//! 2. the head's height above the floor found in the scene points ([`StatureSource::Points`],
//!    [`estimate`]),
//! 3. the package skeleton's own stature ([`StatureSource::Default`]) when there are no points,
//!    no floor in them, or too few frames where the wearer stands or walks.
//!
//! Bone offsets given by the caller ([`crate::OfflineInput::offsets`]) are used as they are
//! ([`StatureSource::Offsets`]; the stature reported is the one of those offsets by the rule below).
//!
//! ## The stature rule (skeleton → stature)
//! [`straight_head_height`]: the head joint's height above the ankle joints with every segment
//! straight and vertical — the path pelvis → head (sum of its bone lengths), plus the hip
//! joints' drop below the pelvis along the spine's first bone, plus thigh and shin (mean of the
//! legs). [`stature_of`] divides it by `HEAD_JOINT_FRACTION − ANKLE_FRACTION` (0.870 − 0.039 of
//! stature): the chin (≈ the head joint of a BVH/Xsens skeleton, at the top of the neck) and the
//! ankle (lateral malleolus) heights of Drillis & Contini's segment proportions (Winter,
//! *Biomechanics and Motor Control of Human Movement*, 4th ed., Fig. 4.1). For the shipped
//! packages' Bandai-Namco skeleton this gives 1.562 m. The rule is linear in the offsets: scaling
//! every offset by s scales the stature by s, so a stature S gives the skeleton
//! `offsets = mean offsets · S / stature_of(mean offsets)`.
//!
//! ## The estimate (head + points → stature)
//! - **Upright frames** ([`upright_frames`]): frames where the head moves like standing or
//!   walking — horizontal speed ≤ 2 m/s, vertical speed ≤ 0.25 m/s (both over ±0.25 s), and the
//!   gaze within 30° of horizontal (|forward · Z| ≤ 0.5).
//! - **Floor**: [`hmd2_core::contact::floor_from_points`] (the densest 2 cm layer 0.8–3 m below
//!   the head), searched below the 5th percentile of the upright heads' heights.
//! - **Head height** h: the 90th percentile of (head z − floor) over the upright frames (the
//!   tallest the wearer stands: squats, bows and sitting stay below it; at least
//!   [`StatureConfig::min_frames`] upright frames are needed).
//! - **Calibration**: `straight_head_height ≈ h / standing_ratio`, where
//!   [`StatureConfig::standing_ratio`] is the median over training sequences of h divided by
//!   their ground-truth skeleton's straight head height (it absorbs posture, walking bob, and
//!   where the training data put the floor: `hmd2 dataset` puts it at the 5th percentile of the
//!   lowest foot joint, [`STANDING_RATIO`] documents the measurement). Then
//!   `stature = h / standing_ratio / (0.870 − 0.039)`.
//! - **Uncertainty** (1σ, m): `stature · sqrt((σ_r / r)² + (σ_h / h)²)` with σ_r the spread of
//!   that ratio over the training sequences (1.4826 · MAD, [`STANDING_RATIO_SPREAD`]) and
//!   `σ_h² = (2 cm/√12)² + ((p95 − p85)/2)² / n_s`: the floor layer's width and how much the
//!   upper head heights scatter, over `n_s` = upright seconds (one independent sample per second).
//! - An estimate outside [`StatureConfig::range_m`] (1.2–2.3 m) is not used: the default is,
//!   with a note saying why. Sitting still also moves like standing: the percentile keeps a seated
//!   stretch out, but a recording in which the wearer never stands reads the seated head height
//!   (a short estimate); give the stature then.
//!
//! Units: metres, seconds; world Z up (the SLAM world, gravity-aligned).
//!
//! ```
//! use hmd2_infer::stature::{self, StatureSource};
//! let skeleton = hmd2_core::Skeleton::xsens23();
//! let default = stature::default_for(&skeleton).unwrap();
//! assert_eq!(default.source, StatureSource::Default);
//! let tall = stature::from_height(&skeleton, 1.9).unwrap();
//! assert!((tall.scale - 1.9 / default.stature_m).abs() < 1e-6);
//! let offsets = tall.offsets(&skeleton);
//! assert!((stature::stature_of(&skeleton, &offsets).unwrap() - 1.9).abs() < 1e-4);
//! ```

use glam::Vec3;
use serde::Serialize;

use hmd2_core::{Iso3, Skeleton};

use crate::error::{InferError, Result};

pub use hmd2_core::skeleton::{ANKLE_FRACTION, HEAD_JOINT_FRACTION};

/// Median over training sequences of (90th-percentile upright head height above the floor in
/// the points) / (the ground-truth skeleton's [`straight_head_height`]): 1.040 over the 152 of
/// 304 `train`-split sequences of `data/bandai-v2` (`hmd2 dataset … --trajectory-noise --split
/// v2`, Bandai-Namco) that had an estimate (the others run or are under 1 s upright); above 1
/// because that data's floor is at the planted toe joint, below the ankle. On the finished build,
/// `cargo run --release -p hmd2-eval --example stature_calibration -- data/bandai-v2 400` gives
/// 1.0404 (343 of 400 training sequences; docs/journal/2026-12-18-wearer-unknown.md).
pub const STANDING_RATIO: f32 = 1.040;
/// Spread (1.4826 · MAD) of that ratio over the same sequences (5th–95th percentile 1.006–1.056).
pub const STANDING_RATIO_SPREAD: f32 = 0.011;

/// Where a stature came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StatureSource {
    /// Estimated from the head's height above the floor in the scene points.
    Points,
    /// Given by the caller (`--height`, `height_m`).
    Override,
    /// The package skeleton's own stature (nothing to estimate from).
    Default,
    /// Bone offsets given by the caller (a calibration file, the ground truth's).
    Offsets,
}

impl StatureSource {
    /// `points`, `override`, `default` or `offsets`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Points => "points",
            Self::Override => "override",
            Self::Default => "default",
            Self::Offsets => "offsets",
        }
    }
}

/// The wearer's stature and what the skeleton is made from (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StatureEstimate {
    /// Stature (m).
    pub stature_m: f32,
    /// 1σ uncertainty (m); 0 for an override or given offsets.
    pub uncertainty_m: f32,
    /// Where it came from.
    pub source: StatureSource,
    /// The uniform scale applied to the package's mean bone offsets (1 for the default; for
    /// [`StatureSource::Offsets`], the offsets' stature over the package's).
    pub scale: f32,
    /// The measured head height above the floor (m, [`StatureSource::Points`] only).
    pub head_height_m: Option<f32>,
    /// The floor found in the points (m, world z), when one was.
    pub floor_z: Option<f32>,
    /// Upright frames the estimate used (0 when not estimated).
    pub upright_frames: usize,
    /// Why the default was used, when it was.
    pub note: Option<String>,
}

impl StatureEstimate {
    /// The package skeleton's mean offsets scaled by [`Self::scale`].
    pub fn offsets(&self, skeleton: &Skeleton) -> Vec<Vec3> {
        skeleton.rest_offsets().into_iter().map(|o| o * self.scale).collect()
    }

    /// A one-line description: `1.62 ± 0.03 m (points)`.
    pub fn describe(&self) -> String {
        let mut s = format!("{:.3} ± {:.3} m ({})", self.stature_m, self.uncertainty_m, self.source.as_str());
        if let Some(n) = &self.note {
            s.push_str(&format!(": {n}"));
        }
        s
    }
}

/// Settings of the estimate (see the module docs; the defaults are the documented rule).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatureConfig {
    /// Percentile of upright head heights taken as the standing head height (0–100).
    pub percentile: f32,
    /// Upright frames: largest horizontal head speed (m/s).
    pub max_speed_m_s: f32,
    /// Upright frames: largest vertical head speed (m/s).
    pub max_vertical_speed_m_s: f32,
    /// Upright frames: largest |forward · Z| of the head (sine of the gaze's pitch).
    pub max_pitch_sin: f32,
    /// Fewest upright frames for an estimate.
    pub min_frames: usize,
    /// Measured head height over the straight head height ([`STANDING_RATIO`]).
    pub standing_ratio: f32,
    /// Spread of that ratio ([`STANDING_RATIO_SPREAD`]).
    pub standing_ratio_spread: f32,
    /// Estimates outside this range (m) are not used.
    pub range_m: (f32, f32),
    /// Frame rate of the head poses (Hz).
    pub fps: f32,
}

impl Default for StatureConfig {
    fn default() -> Self {
        Self {
            percentile: 90.0,
            max_speed_m_s: 2.0,
            max_vertical_speed_m_s: 0.25,
            max_pitch_sin: 0.5,
            min_frames: 60,
            standing_ratio: STANDING_RATIO,
            standing_ratio_spread: STANDING_RATIO_SPREAD,
            range_m: (1.2, 2.3),
            fps: hmd2_core::ENGINE_FPS as f32,
        }
    }
}

/// The head joint's height above the ankles with every segment straight and vertical (m; see the
/// module docs): [`Skeleton::straight_head_height`], the one definition, in hmd2-core.
pub fn straight_head_height(skeleton: &Skeleton, offsets: &[Vec3]) -> Result<f32> {
    Ok(skeleton.straight_head_height(offsets)?)
}

/// The stature of a skeleton with these offsets (m): [`Skeleton::stature_m`],
/// [`straight_head_height`] / (`HEAD_JOINT_FRACTION` − `ANKLE_FRACTION`).
pub fn stature_of(skeleton: &Skeleton, offsets: &[Vec3]) -> Result<f32> {
    Ok(skeleton.stature_m(offsets)?)
}

/// The package skeleton's own stature ([`StatureSource::Default`]).
pub fn default_for(skeleton: &Skeleton) -> Result<StatureEstimate> {
    Ok(StatureEstimate {
        stature_m: stature_of(skeleton, &skeleton.rest_offsets())?,
        uncertainty_m: 0.0,
        source: StatureSource::Default,
        scale: 1.0,
        head_height_m: None,
        floor_z: None,
        upright_frames: 0,
        note: None,
    })
}

fn default_because(skeleton: &Skeleton, note: impl Into<String>) -> Result<StatureEstimate> {
    Ok(StatureEstimate { note: Some(note.into()), ..default_for(skeleton)? })
}

/// The skeleton for a stature given by the caller ([`StatureSource::Override`]); it must be
/// finite and within 0.5–3 m.
pub fn from_height(skeleton: &Skeleton, height_m: f32) -> Result<StatureEstimate> {
    if !(height_m.is_finite() && (0.5..=3.0).contains(&height_m)) {
        return Err(InferError::invalid("height_m (--height)", format!("{height_m} m is not a stature in 0.5–3 m")));
    }
    let d = default_for(skeleton)?;
    Ok(StatureEstimate { stature_m: height_m, source: StatureSource::Override, scale: height_m / d.stature_m, ..d })
}

/// The stature of bone offsets given by the caller ([`StatureSource::Offsets`]).
pub fn from_offsets(skeleton: &Skeleton, offsets: &[Vec3]) -> Result<StatureEstimate> {
    let d = default_for(skeleton)?;
    let s = stature_of(skeleton, offsets)?;
    Ok(StatureEstimate { stature_m: s, source: StatureSource::Offsets, scale: s / d.stature_m, ..d })
}

/// Which frames move like standing or walking (see the module docs): speeds over ±0.25 s.
#[allow(non_snake_case)]
pub fn upright_frames(T_world_head: &[Iso3], config: &StatureConfig) -> Vec<bool> {
    let n = T_world_head.len();
    let half = half_span(config);
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half).min(n.saturating_sub(1)));
            b > a
                && is_upright(&T_world_head[a], &T_world_head[i], &T_world_head[b], (b - a) as f32 / config.fps, config)
        })
        .collect()
}

/// Frames in 0.25 s.
fn half_span(config: &StatureConfig) -> usize {
    ((config.fps * 0.25).round() as usize).max(1)
}

/// Whether the head at `mid` moves like standing or walking, from the heads `dt` seconds apart
/// around it.
fn is_upright(a: &Iso3, mid: &Iso3, b: &Iso3, dt: f32, config: &StatureConfig) -> bool {
    let v = (b.translation - a.translation) / dt;
    let forward = mid.rotation * Vec3::X;
    v.truncate().length() <= config.max_speed_m_s
        && v.z.abs() <= config.max_vertical_speed_m_s
        && forward.z.abs() <= config.max_pitch_sin
}

/// Upright head heights (world z, m) as a histogram of 1 cm bins over ±[`HEIGHT_SPAN_M`] of the
/// first one: what the estimate needs, for a whole sequence or the frames a tracker has seen so
/// far (fixed memory; adding allocates nothing after the first height).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HeadHeights {
    /// The bin of the first height, minus the span.
    origin: i32,
    bins: Vec<u32>,
    count: usize,
}

/// Heights more than this far (m) from the first one added are not counted.
pub const HEIGHT_SPAN_M: f32 = 4.0;

impl HeadHeights {
    /// Adds one upright frame's head height (world z, m); non-finite values, and values more than
    /// [`HEIGHT_SPAN_M`] from the first, are skipped.
    pub fn add(&mut self, z: f32) {
        if !(z.is_finite() && z.abs() < 1.0e5) {
            return;
        }
        let span = (HEIGHT_SPAN_M * 100.0) as i32;
        let bin = (z * 100.0).floor() as i32;
        if self.bins.is_empty() {
            self.origin = bin - span;
            self.bins = vec![0; 2 * span as usize + 1];
        }
        let i = bin - self.origin;
        if (0..self.bins.len() as i32).contains(&i) {
            self.bins[i as usize] += 1;
            self.count += 1;
        }
    }

    /// Frames added.
    pub fn len(&self) -> usize {
        self.count
    }

    /// Whether none was added.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The `q`-th percentile (0–100) of the heights (bin centres, m); `None` when empty.
    pub fn percentile(&self, q: f32) -> Option<f32> {
        if self.count == 0 {
            return None;
        }
        let rank = ((q / 100.0).clamp(0.0, 1.0) * (self.count - 1) as f32).round() as usize;
        let mut seen = 0usize;
        let centre = |i: usize| (self.origin as f32 + i as f32 + 0.5) / 100.0;
        for (i, &c) in self.bins.iter().enumerate() {
            seen += c as usize;
            if seen > rank {
                return Some(centre(i));
            }
        }
        self.bins.iter().rposition(|&c| c > 0).map(centre)
    }
}

/// The estimate from upright head heights and scene points (see the module docs); the default
/// with a note when it cannot be made.
pub fn estimate_from_heights(
    skeleton: &Skeleton,
    heights: &HeadHeights,
    points: &[Vec3],
    config: &StatureConfig,
) -> Result<StatureEstimate> {
    if points.is_empty() {
        return default_because(skeleton, "no scene points: the package's mean stature is used");
    }
    if heights.len() < config.min_frames.max(1) {
        return default_because(
            skeleton,
            format!(
                "{} frames where the wearer stands or walks, {} needed: the package's mean stature is used",
                heights.len(),
                config.min_frames
            ),
        );
    }
    let low = heights.percentile(5.0).unwrap_or(0.0);
    let Some(floor) = hmd2_core::contact::floor_from_points(points, &[Iso3::from_translation(Vec3::Z * low)]) else {
        return default_because(skeleton, "no floor in the scene points: the package's mean stature is used");
    };
    let p = |q: f32| heights.percentile(q).unwrap_or(0.0) - floor;
    let h = p(config.percentile);
    let d = default_for(skeleton)?;
    let straight = h / config.standing_ratio;
    let stature = straight / (HEAD_JOINT_FRACTION - ANKLE_FRACTION);
    let seconds = (heights.len() as f32 / config.fps).max(1.0);
    let sigma_h2 = (0.02f32 * 0.02 / 12.0) + ((p(95.0) - p(85.0)) / 2.0).powi(2) / seconds;
    let rel = ((config.standing_ratio_spread / config.standing_ratio).powi(2) + sigma_h2 / (h * h).max(1e-6)).sqrt();
    let (lo, hi) = config.range_m;
    if !(stature.is_finite() && (lo..=hi).contains(&stature)) {
        return Ok(StatureEstimate {
            head_height_m: Some(h),
            floor_z: Some(floor),
            upright_frames: heights.len(),
            note: Some(format!(
                "the head is {h:.2} m above the floor in the points, a stature of {stature:.2} m, outside {lo}–{hi} m: \
                 the package's mean stature is used"
            )),
            ..d
        });
    }
    Ok(StatureEstimate {
        stature_m: stature,
        uncertainty_m: stature * rel,
        source: StatureSource::Points,
        scale: stature / d.stature_m,
        head_height_m: Some(h),
        floor_z: Some(floor),
        upright_frames: heights.len(),
        note: None,
    })
}

/// Estimates the stature of a whole recording: 60 Hz `T_world_head` and its scene points
/// (`None` or empty: the default, with a note).
#[allow(non_snake_case)]
pub fn estimate(
    skeleton: &Skeleton,
    T_world_head: &[Iso3],
    points: Option<&[Vec3]>,
    config: &StatureConfig,
) -> Result<StatureEstimate> {
    let mut heights = HeadHeights::default();
    for (t, up) in T_world_head.iter().zip(upright_frames(T_world_head, config)) {
        if up {
            heights.add(t.translation.z);
        }
    }
    estimate_from_heights(skeleton, &heights, points.unwrap_or(&[]), config)
}

/// How the skeleton of a run is chosen: given offsets, else an override, else the estimate from
/// the head and points (see the module docs). Returns the offsets and the estimate.
#[allow(non_snake_case)]
pub fn resolve(
    skeleton: &Skeleton,
    offsets: Option<&[Vec3]>,
    height_m: Option<f32>,
    T_world_head: &[Iso3],
    points: Option<&[Vec3]>,
) -> Result<(Vec<Vec3>, StatureEstimate)> {
    if let Some(o) = offsets {
        if o.len() != skeleton.len() {
            return Err(InferError::invalid(
                "OfflineInput::offsets",
                format!("{} bone offsets for {} joints", o.len(), skeleton.len()),
            ));
        }
        return Ok((o.to_vec(), from_offsets(skeleton, o)?));
    }
    let e = match height_m {
        Some(h) => from_height(skeleton, h)?,
        None => estimate(skeleton, T_world_head, points, &StatureConfig::default())?,
    };
    Ok((e.offsets(skeleton), e))
}

/// The tracker's running estimate: upright head heights over the frames seen so far (causal:
/// a frame's speed is known 0.25 s later), re-estimated once per second of frames (see
/// [`crate::tracker`] for when the skeleton changes). Pushing allocates nothing.
#[derive(Debug, Clone)]
pub(crate) struct LiveStature {
    config: StatureConfig,
    recent: std::collections::VecDeque<Iso3>,
    heights: HeadHeights,
    ticks: u64,
    due: bool,
}

impl LiveStature {
    pub(crate) fn new() -> Self {
        let config = StatureConfig::default();
        Self {
            recent: std::collections::VecDeque::with_capacity(2 * half_span(&config) + 1),
            config,
            heights: HeadHeights::default(),
            ticks: 0,
            due: false,
        }
    }

    /// Adds one 60 Hz head pose (a segment's frames, in order); once a second of frames the
    /// estimate becomes due ([`Self::take_due`]).
    #[allow(non_snake_case)]
    pub(crate) fn push(&mut self, T_world_head: &Iso3) {
        let half = half_span(&self.config);
        if self.recent.len() == 2 * half + 1 {
            self.recent.pop_front();
        }
        self.recent.push_back(*T_world_head);
        if self.recent.len() == 2 * half + 1 {
            let (a, mid, b) = (&self.recent[0], &self.recent[half], &self.recent[2 * half]);
            if is_upright(a, mid, b, (2 * half) as f32 / self.config.fps, &self.config) {
                self.heights.add(mid.translation.z);
            }
        }
        self.ticks += 1;
        if self.ticks.is_multiple_of(self.config.fps.round().max(1.0) as u64) {
            self.due = true;
        }
    }

    /// Whether a re-estimate is due (and clears it).
    pub(crate) fn take_due(&mut self) -> bool {
        std::mem::take(&mut self.due)
    }

    /// A new segment: speeds are not measured across a gap.
    pub(crate) fn new_segment(&mut self) {
        self.recent.clear();
    }

    pub(crate) fn estimate(&self, skeleton: &Skeleton, points: &[Vec3]) -> Result<StatureEstimate> {
        estimate_from_heights(skeleton, &self.heights, points, &self.config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    /// A walk at 1.2 m/s along +X with the head at `z` (± a 2 cm bob), and a floor of points at 0.
    fn walk(frames: usize, z: f32) -> (Vec<Iso3>, Vec<Vec3>) {
        let heads = (0..frames)
            .map(|i| {
                let t = i as f32 / 60.0;
                let bob = 0.02 * (2.0 * std::f32::consts::PI * 1.8 * t).sin().abs();
                Iso3::new(Quat::IDENTITY, Vec3::new(1.2 * t, 0.0, z - 0.02 + bob))
            })
            .collect();
        let mut pts = Vec::new();
        for i in 0..60 {
            for k in 0..20 {
                pts.push(Vec3::new(i as f32 * 0.1, k as f32 * 0.1 - 1.0, 0.003 * ((i + k) % 3) as f32));
            }
        }
        (heads, pts)
    }

    #[test]
    fn xsens_and_bandai_statures_follow_the_rule() {
        let x = Skeleton::xsens23();
        let s = stature_of(&x, &x.rest_offsets()).unwrap();
        // Xsens default (one real adult MVN calibration): pelvis→head 0.583 m, legs 0.796 m.
        assert!((1.60..1.72).contains(&s), "{s}");
        // Scaling the offsets scales the stature.
        let o2: Vec<Vec3> = x.rest_offsets().iter().map(|o| *o * 1.1).collect();
        assert!((stature_of(&x, &o2).unwrap() - 1.1 * s).abs() < 1e-4);
    }

    #[test]
    fn a_synthetic_walk_of_known_stature_is_estimated_within_3_cm() {
        let sk = Skeleton::xsens23();
        let c = StatureConfig::default();
        for target in [1.50f32, 1.75, 1.95] {
            // The head height the calibrated rule expects for this stature.
            let z = target * (HEAD_JOINT_FRACTION - ANKLE_FRACTION) * c.standing_ratio;
            let (heads, pts) = walk(600, z);
            let e = estimate(&sk, &heads, Some(&pts), &c).unwrap();
            assert_eq!(e.source, StatureSource::Points, "{e:?}");
            assert!((e.stature_m - target).abs() < 0.03, "{target}: {e:?}");
            assert!(e.uncertainty_m > 0.0 && e.uncertainty_m < 0.05, "{e:?}");
            let off = e.offsets(&sk);
            assert!((stature_of(&sk, &off).unwrap() - e.stature_m).abs() < 1e-3);
        }
    }

    #[test]
    fn without_points_or_upright_frames_the_default_is_used_and_said() {
        let sk = Skeleton::xsens23();
        let (heads, pts) = walk(600, 1.5);
        let e = estimate(&sk, &heads, None, &StatureConfig::default()).unwrap();
        assert_eq!((e.source, e.scale), (StatureSource::Default, 1.0));
        assert!(e.note.as_deref().unwrap().contains("no scene points"));
        // Running at 4 m/s: no upright frame.
        let fast: Vec<Iso3> =
            heads.iter().map(|h| Iso3::from_translation(h.translation * Vec3::new(4.0, 1.0, 1.0))).collect();
        let e = estimate(&sk, &fast, Some(&pts), &StatureConfig::default()).unwrap();
        assert_eq!(e.source, StatureSource::Default);
        assert!(e.note.unwrap().contains("stands or walks"));
    }

    #[test]
    fn override_and_offsets_win() {
        let sk = Skeleton::xsens23();
        let (heads, pts) = walk(600, 1.5);
        let (o, e) = resolve(&sk, None, Some(1.8), &heads, Some(&pts)).unwrap();
        assert_eq!(e.source, StatureSource::Override);
        assert!((stature_of(&sk, &o).unwrap() - 1.8).abs() < 1e-4);
        let given = sk.rest_offsets();
        let (o, e) = resolve(&sk, Some(&given), Some(1.8), &heads, Some(&pts)).unwrap();
        assert_eq!((o, e.source), (given, StatureSource::Offsets));
        assert!(matches!(from_height(&sk, f32::NAN), Err(InferError::InvalidArgument { .. })));
        assert!(matches!(from_height(&sk, 4.0), Err(InferError::InvalidArgument { .. })));
    }

    #[test]
    fn the_live_estimate_matches_the_offline_one() {
        let sk = Skeleton::xsens23();
        let (heads, pts) = walk(600, 1.5);
        let mut live = LiveStature::new();
        let mut ticks = 0;
        for h in &heads {
            live.push(h);
            ticks += live.take_due() as usize;
        }
        assert_eq!(ticks, 10);
        let a = live.estimate(&sk, &pts).unwrap();
        let b = estimate(&sk, &heads, Some(&pts), &StatureConfig::default()).unwrap();
        assert!((a.stature_m - b.stature_m).abs() < 0.01, "{a:?} {b:?}");
    }
}
