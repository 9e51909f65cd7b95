//! Offline sampler and streaming tracker on the tiny random package: windowing, determinism,
//! diversity, offline = streaming, dropped frames, tracking loss, reset, incremental points,
//! display-time queries, threads and a memory soak.

mod common;

use common::*;
use glam::Vec3;
use hmd2_core::Iso3;
use hmd2_infer::sampler::{sample_sequence, BodyFrame, OfflineInput, OfflineOptions};
use hmd2_infer::scene::SceneConfig;
use hmd2_infer::tracker::{HeadSample, Tracker, TrackerConfig};

fn angle(a: glam::Quat, b: glam::Quat) -> f32 {
    hmd2_core::rotation::angle_between_rad(a, b)
}

/// The stature the comparisons of offline and streaming runs fix, so both use one skeleton (the
/// tracker's own estimate changes as the points and frames come in).
const HEIGHT_M: f32 = 1.7;

fn offline(poses: &[Iso3], points: Option<&[Vec3]>, latency: usize, seed: u64, k: usize) -> Vec<hmd2_core::Motion> {
    let mut e = engine(k);
    let input = OfflineInput { T_world_head: poses, points, image: None, offsets: None, height_m: Some(HEIGHT_M) };
    sample_sequence(&mut e, &input, &OfflineOptions { latency, seed, ..Default::default() }, |_, _| {}).unwrap().motions
}

#[test]
fn offline_output_is_stitched_complete_and_deterministic() {
    let (poses, points) = walk(200, 1);
    let a = offline(&poses, Some(&points), 10, 7, 1);
    let b = offline(&poses, Some(&points), 10, 7, 1);
    assert_eq!(a[0].frames(), 200);
    assert_eq!(a[0].local_rotations, b[0].local_rotations, "same seed, same motion");
    // Every frame's head joint is on the measured head.
    let heads = a[0].T_world_head();
    for (h, p) in heads.iter().zip(&poses) {
        assert!((h.translation - p.translation).length() < 1e-4);
        assert!(angle(h.rotation, p.rotation) < 1e-3);
    }
    let c = offline(&poses, Some(&points), 10, 8, 1);
    assert_ne!(a[0].local_rotations, c[0].local_rotations, "another seed, another sample");
}

#[test]
fn pc_pipeline_thread_gives_the_same_motion() {
    use hmd2_infer::sampler::sample_sequence_single_thread;
    let (poses, points) = walk(1300, 13);
    let input =
        OfflineInput { T_world_head: &poses, points: Some(&points), image: None, offsets: None, height_m: None };
    let o = OfflineOptions { latency: 24, seed: 1, ..Default::default() };
    let a = sample_sequence(&mut engine(1), &input, &o, |_, _| {}).unwrap();
    let b = sample_sequence_single_thread(&mut engine(1), &input, &o, |_, _| {}).unwrap();
    assert!(a.used_pc && b.used_pc);
    assert_eq!(a.motions[0].local_rotations, b.motions[0].local_rotations);
    assert!(a.timings.pc_encoder > std::time::Duration::ZERO && a.timings.voxels > std::time::Duration::ZERO);
}

#[test]
fn samples_are_diverse_and_independent_of_k() {
    let (poses, points) = walk(100, 2);
    let three = offline(&poses, Some(&points), 10, 3, 3);
    let one = offline(&poses, Some(&points), 10, 3, 1);
    assert_eq!(three.len(), 3);
    assert_ne!(three[0].local_rotations, three[1].local_rotations);
    for (x, y) in three[0].local_rotations.iter().zip(&one[0].local_rotations) {
        assert!(angle(*x, *y) < 1e-3, "sample 0 does not depend on K");
    }
}

/// The mean of K samples (`mean_of_samples`) as one body, at a given initial-noise scale τ.
fn offline_mean(poses: &[Iso3], points: Option<&[Vec3]>, k: usize, temperature: f32) -> Vec<hmd2_core::Motion> {
    let options = hmd2_infer::EngineOptions {
        samples: k,
        mean_of_samples: true,
        temperature: Some(temperature),
        ..Default::default()
    };
    let mut e = hmd2_infer::Engine::new(tiny(), &options).unwrap();
    assert_eq!(e.outputs(), 1);
    let input = OfflineInput { T_world_head: poses, points, image: None, offsets: None, height_m: None };
    sample_sequence(&mut e, &input, &OfflineOptions { latency: 10, seed: 3, ..Default::default() }, |_, _| {})
        .unwrap()
        .motions
}

#[test]
fn mean_of_samples_is_one_stitched_body_between_the_samples() {
    let (poses, points) = walk(100, 2);
    let mean = offline_mean(&poses, Some(&points), 3, 1.0);
    assert_eq!(mean.len(), 1, "one body, not K");
    assert_eq!(mean[0].frames(), 100);
    for (h, p) in mean[0].T_world_head().iter().zip(&poses) {
        assert!((h.translation - p.translation).length() < 1e-4, "the mean is stitched to the head");
    }
    let samples = offline(&poses, Some(&points), 10, 3, 3);
    let j = mean[0].joints();
    let head = mean[0].skeleton.head();
    // Away from the head (whose rotation stitching recomputes), the mean rotation is nearer the
    // samples than they are to each other: it is their centre (an equilateral triangle's is at
    // 0.58 of a side), not one of them (which would be at 2/3 of the mean pairwise angle).
    let (mut to_mean, mut between) = (0.0f64, 0.0f64);
    for (i, q) in mean[0].local_rotations.iter().enumerate().filter(|(i, _)| i % j != head) {
        let s: Vec<glam::Quat> = samples.iter().map(|m| m.local_rotations[i]).collect();
        to_mean += s.iter().map(|x| angle(*q, *x) as f64).sum::<f64>() / 3.0;
        between += (angle(s[0], s[1]) + angle(s[1], s[2]) + angle(s[0], s[2])) as f64 / 3.0;
    }
    assert!(between > 0.0, "the tiny package's samples differ");
    assert!(to_mean < 0.62 * between, "mean-to-sample {to_mean:.1} vs sample-to-sample {between:.1}");
    // At τ = 0 the K samples are the same, so their mean is the one sample.
    let one = offline(&poses, Some(&points), 10, 3, 1);
    let one_t0 = {
        let mut e = hmd2_infer::Engine::new(
            tiny(),
            &hmd2_infer::EngineOptions { temperature: Some(0.0), ..Default::default() },
        )
        .unwrap();
        let input =
            OfflineInput { T_world_head: &poses, points: Some(&points), image: None, offsets: None, height_m: None };
        sample_sequence(&mut e, &input, &OfflineOptions { latency: 10, seed: 3, ..Default::default() }, |_, _| {})
            .unwrap()
            .motions
    };
    assert_ne!(one[0].local_rotations, one_t0[0].local_rotations);
    let mean_t0 = offline_mean(&poses, Some(&points), 4, 0.0);
    for (x, y) in mean_t0[0].local_rotations.iter().zip(&one_t0[0].local_rotations) {
        assert!(angle(*x, *y) < 1e-4);
    }
}

#[test]
fn short_sequences_and_any_latency_work() {
    let (poses, points) = walk(300, 3);
    for n in [1usize, 5, 31, 32, 33, 75] {
        let m = offline(&poses[..n], Some(&points), 10, 0, 1);
        assert_eq!(m[0].frames(), n);
    }
    for h in [1usize, 16, 32, 180] {
        let m = offline(&poses[..150], None, h, 0, 1);
        assert_eq!(m[0].frames(), 150);
        assert!(m[0].local_rotations.iter().all(|q| q.is_finite()));
    }
}

fn run_tracker(t: &mut Tracker, samples: &[HeadSample]) -> Vec<BodyFrame> {
    let mut out = Vec::new();
    for s in samples {
        t.push(s.clone()).unwrap();
        t.drain_into(&mut out);
    }
    out
}

fn tracker(config: TrackerConfig) -> Tracker {
    Tracker::new(engine(1), config).unwrap()
}

#[test]
fn streaming_matches_offline_on_the_same_frames() {
    let (poses, points) = walk(240, 4);
    let off = offline(&poses, Some(&points), 10, 5, 1);
    let mut t = tracker(TrackerConfig {
        seed: 5,
        latency: Some(10),
        height_m: Some(HEIGHT_M),
        scene: SceneConfig { dedup_cell_m: None, ..Default::default() },
        ..Default::default()
    });
    t.add_points(&points);
    let mut frames = run_tracker(&mut t, &samples(&poses));
    // Windows every 10 frames: before the flush all but the last ≤ 10 frames are out.
    assert!(frames.len() >= 230 - 10 && frames.len() <= 240, "{}", frames.len());
    t.flush().unwrap();
    t.drain_into(&mut frames);
    assert_eq!(frames.len(), 240);
    let g = off[0].global_transforms();
    let j = off[0].joints();
    let mut worst = 0.0f32;
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.frame, i as u64);
        assert!((f.time_s - i as f64 / 60.0).abs() < 1e-9);
        for (a, b) in f.T_world_joint.iter().zip(&g[i * j..(i + 1) * j]) {
            worst = worst.max((a.translation - b.translation).length());
        }
    }
    assert!(worst < 1e-3, "streaming and offline differ by {worst} m");
}

#[test]
fn first_output_after_one_window_then_every_h_frames() {
    let (poses, _) = walk(100, 5);
    let mut t = tracker(TrackerConfig { latency: Some(10), ..Default::default() });
    let mut counts = Vec::new();
    for s in samples(&poses) {
        counts.push(t.push(s).unwrap());
    }
    // T = 32: nothing for 31 frames, all 32 at frame 32, then 10 every 10 frames.
    assert!(counts[..31].iter().all(|&c| c == 0));
    assert_eq!(counts[31], 32);
    assert_eq!(counts[41], 10);
    assert_eq!(counts[32..41].iter().sum::<usize>(), 0);
    assert_eq!(t.stats().frames_out, 32 + 10 * 6);
}

#[test]
fn dropped_and_irregular_samples_are_resampled_to_60_hz() {
    let (poses, points) = walk(600, 6);
    let mut s = samples(&poses);
    // Drop 40 % of the samples (never more than 5 in a row), jitter the rest by ±3 ms, and
    // repeat one sample (out of order).
    let mut rng = hmd2_voxel::synthetic::Rng::new(9);
    let mut kept = Vec::new();
    let mut run = 0;
    for (i, x) in s.iter_mut().enumerate() {
        if i > 0 && rng.unit() < 0.4 && run < 5 {
            run += 1;
            continue;
        }
        run = 0;
        if i > 0 {
            x.time_s += rng.range(-0.003, 0.003) as f64;
        }
        kept.push(x.clone());
    }
    kept.insert(10, kept[9].clone());
    let mut t = tracker(TrackerConfig::default());
    t.add_points(&points);
    let mut frames = run_tracker(&mut t, &kept);
    t.flush().unwrap();
    t.drain_into(&mut frames);
    let st = t.stats();
    assert_eq!(st.segments, 1);
    assert_eq!(st.out_of_order, 1);
    let span = kept.last().unwrap().time_s - kept[0].time_s;
    assert_eq!(frames.len(), (span * 60.0).floor() as usize + 1);
    for w in frames.windows(2) {
        assert!((w[1].time_s - w[0].time_s - 1.0 / 60.0).abs() < 1e-9);
    }
    // Interpolated heads follow the true ones (the synthetic walk turns sharply at its waypoints,
    // where a chord over 6 missing frames cuts the corner by a few cm).
    let mut worst = 0.0f32;
    for f in &frames {
        let i = (f.time_s * 60.0).round() as usize;
        worst = worst.max((f.T_world_head.translation - poses[i].translation).length());
    }
    assert!(worst < 0.05, "interpolated head off by {worst} m");
}

#[test]
fn tracking_loss_ends_a_segment_and_tracking_resumes() {
    let (poses, _) = walk(600, 7);
    let mut s = samples(&poses);
    // 4.0–5.0 s: tracking lost (quality 0).
    for x in s.iter_mut().filter(|x| x.time_s > 4.0 && x.time_s < 5.0) {
        x.quality = 0.0;
    }
    let mut t = tracker(TrackerConfig::default());
    let mut frames = run_tracker(&mut t, &s);
    t.flush().unwrap();
    t.drain_into(&mut frames);
    let st = t.stats();
    assert_eq!(st.segments, 2, "{st:?}");
    assert!(st.low_quality > 50);
    // Segment 1 was finalised completely (0..=4.0 s: 241 frames); none inside the loss.
    assert!(frames.iter().all(|f| !(f.time_s > 4.0 + 1e-9 && f.time_s < 5.0 - 1e-9)));
    assert_eq!(frames.iter().filter(|f| f.time_s <= 4.0 + 1e-9).count(), 241);
    let second: Vec<_> = frames.iter().filter(|f| f.time_s >= 5.0 - 1e-9).collect();
    assert_eq!(second.len(), 600 - 300);
    assert!(frames.windows(2).all(|w| w[1].frame > w[0].frame));
    // A gap without samples at all does the same.
    let gap: Vec<HeadSample> = samples(&poses).into_iter().filter(|x| !(x.time_s > 2.0 && x.time_s < 3.0)).collect();
    let mut t = tracker(TrackerConfig::default());
    run_tracker(&mut t, &gap);
    assert_eq!(t.stats().segments, 2);
}

#[test]
fn reset_forgets_the_session_and_restarts_deterministically() {
    let (poses, points) = walk(300, 8);
    let s = samples(&poses);
    let mut t = tracker(TrackerConfig::default());
    t.add_points(&points);
    run_tracker(&mut t, &s[..150]);
    assert!(t.pose_at(1.0).unwrap().is_some());
    t.reset();
    assert!(t.drain().is_empty());
    assert!(t.pose_at(1.0).unwrap().is_none());
    assert_eq!(t.stats().resets, 1);
    assert!(t.stats().scene_points > 0, "points survive a reset");
    let after = run_tracker(&mut t, &s);
    let mut fresh = tracker(TrackerConfig::default());
    fresh.add_points(&points);
    let want = run_tracker(&mut fresh, &s);
    assert_eq!(after.len(), want.len());
    for (a, b) in after.iter().zip(&want) {
        assert_eq!(a.time_s, b.time_s);
        assert_eq!(a.local_rotations, b.local_rotations);
    }
    t.clear_points();
    assert_eq!(t.stats().scene_points, 0);
}

#[test]
fn points_arriving_over_time_switch_the_pc_condition_on() {
    let (poses, points) = walk(400, 9);
    let s = samples(&poses);
    let mut without = tracker(TrackerConfig::default());
    let a = run_tracker(&mut without, &s);
    let mut with = tracker(TrackerConfig::default());
    let mut b = Vec::new();
    for (i, x) in s.iter().enumerate() {
        if i >= 100 && i % 30 == 0 {
            // SLAM finds the scene bit by bit.
            let chunk = points.len() / 8;
            let c = ((i - 100) / 30).min(7);
            with.add_points(&points[c * chunk..(c + 1) * chunk]);
        }
        with.push(x.clone()).unwrap();
        with.drain_into(&mut b);
    }
    assert_eq!(a.len(), b.len());
    assert!(with.stats().scene_rebuilds >= 2, "{:?}", with.stats());
    assert!(with.stats().scene_points > 0);
    // Before any point, identical (null PC feature); later, the scene changes the body.
    assert_eq!(a[0].local_rotations, b[0].local_rotations);
    assert_ne!(a.last().unwrap().local_rotations, b.last().unwrap().local_rotations);
}

#[test]
fn pose_at_display_time() {
    let (poses, _) = walk(200, 10);
    let s = samples(&poses);
    let mut t = tracker(TrackerConfig::default());
    let frames = run_tracker(&mut t, &s);
    let last = frames.last().unwrap();
    // Inside the finalised range: interpolated between neighbours.
    let n = frames.len();
    let mid = (frames[n - 20].time_s + frames[n - 19].time_s) / 2.0;
    let p = t.pose_at(mid).unwrap().unwrap();
    assert_eq!(p.extrapolated_s, 0.0);
    let h = t.skeleton().head();
    let want = frames[n - 20].T_world_joint[h].translation.lerp(frames[n - 19].T_world_joint[h].translation, 0.5);
    assert!((p.T_world_joint[h].translation - want).length() < 1e-5);
    // Ahead of it: the newest body on the newest measured head.
    let now = s.last().unwrap().time_s;
    let p = t.pose_at(now).unwrap().unwrap();
    assert!((p.extrapolated_s - (now - last.time_s)).abs() < 1e-9 && p.extrapolated_s > 0.0);
    assert!((p.T_world_joint[h].translation - poses[199].translation).length() < 1e-4);
}

#[test]
fn fed_from_another_thread() {
    fn assert_send<T: Send>() {}
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send::<Tracker>();
    assert_send_sync::<hmd2_infer::tracker::TrackerFeeder>();
    assert_send_sync::<hmd2_infer::tracker::PoseReader>();
    let (poses, points) = walk(300, 11);
    let s = samples(&poses);
    let mut t = tracker(TrackerConfig::default());
    let feeder = t.feeder();
    let reader = t.pose_reader();
    let producer = std::thread::spawn(move || {
        feeder.add_points(points);
        for x in s {
            while !feeder.push(x.clone()) {
                std::thread::yield_now();
            }
        }
    });
    let render = std::thread::spawn(move || {
        let mut seen = 0;
        for _ in 0..2000 {
            if reader.pose_at(2.0).unwrap().is_some() {
                seen += 1;
            }
            std::thread::yield_now();
        }
        seen
    });
    let mut frames = Vec::new();
    while !producer.is_finished() || t.stats().samples < 300 {
        t.pump().unwrap();
        t.drain_into(&mut frames);
        std::thread::yield_now();
    }
    producer.join().unwrap();
    t.pump().unwrap();
    t.drain_into(&mut frames);
    render.join().unwrap();
    assert_eq!(t.stats().samples, 300);
    assert!(t.stats().scene_points > 0);
    assert!(frames.len() >= 280, "{}", frames.len());
}

fn rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()
}

/// Simulated 60 Hz input at full speed, with scene points arriving every second; buffers must
/// not grow and the process's memory must stay flat.
fn soak(minutes: usize) {
    let frames = minutes * 3600;
    let lap = 3600; // one minute of walking, repeated with an offset so the scene keeps growing
    let (poses, points) = walk(lap, 12);
    #[allow(non_snake_case)]
    let T_head_device = hmd2_core::calibration::default_T_device_head().inverse();
    let mut t = tracker(TrackerConfig {
        scene: SceneConfig { max_points: 60_000, ..Default::default() },
        ..Default::default()
    });
    let mut out = Vec::new();
    let mut footprints = Vec::new();
    let mut rss = Vec::new();
    for i in 0..frames {
        let lapn = (i / lap) as f32;
        let shift = Vec3::new(0.0, 30.0 * lapn, 0.0);
        let p = poses[i % lap];
        let head = Iso3::new(p.rotation, p.translation + shift);
        if i % 60 == 0 {
            let k = (i % lap) / 60;
            let chunk = points.len() / 60;
            let pts: Vec<Vec3> = points[k * chunk..(k + 1) * chunk].iter().map(|q| *q + shift).collect();
            t.add_points(&pts);
        }
        t.push(HeadSample::new(i as f64 / 60.0, head * T_head_device)).unwrap();
        out.clear();
        t.drain_into(&mut out);
        if i % 3600 == 3599 {
            footprints.push(t.footprint());
            rss.push(rss_kib().unwrap_or(0));
        }
    }
    let st = t.stats();
    assert_eq!(st.segments, 1);
    assert!(st.frames_out as usize >= frames - 10);
    assert!(st.scene_rebuilds > 0);
    // After the first minute nothing grows.
    let f = &footprints[1..];
    for x in f {
        assert!(x.window.frames <= 32 + 10 + 1, "{x:?}");
        assert!(x.queued == 0 && x.history <= 2 * 60 + 2 && x.head_history <= 60, "{x:?}");
        assert!(x.pending <= 32, "{x:?}");
        assert!(x.scene_points <= 60_000, "{x:?}");
    }
    if rss.len() >= 3 && rss[1] > 0 {
        let growth = *rss.last().unwrap() as i64 - rss[1] as i64;
        assert!(growth < 32 * 1024, "RSS grew by {growth} KiB over the run: {rss:?}");
    }
    eprintln!("soak {minutes} min: {st:?}; RSS KiB per minute {rss:?}");
}

#[test]
fn soak_three_minutes_flat_memory() {
    soak(3);
}

/// One hour of 60 Hz input at full speed (~2 min). Runs in CI (`CI=true`) or with `HMD2_SOAK=1`;
/// elsewhere it is skipped so that `cargo test` stays quick.
#[test]
fn soak_one_hour() {
    let on = |k: &str| std::env::var(k).is_ok_and(|v| !v.is_empty() && v != "0" && v != "false");
    if !(on("CI") || on("HMD2_SOAK")) {
        eprintln!("skipped: set HMD2_SOAK=1 (CI sets CI=true) to run the one-hour soak");
        return;
    }
    soak(60);
}

#[test]
fn eta_and_regressor_packages() {
    use hmd2_infer::{Engine, EngineOptions, ModelPackage};
    let (poses, points) = walk(120, 14);
    let input =
        OfflineInput { T_world_head: &poses, points: Some(&points), image: None, offsets: None, height_m: None };
    let run = |eta: f64, steps: usize, seed: u64| {
        let mut e =
            Engine::new(tiny(), &EngineOptions { eta: Some(eta), steps: Some(steps), ..Default::default() }).unwrap();
        sample_sequence(&mut e, &input, &OfflineOptions { latency: 10, seed, ..Default::default() }, |_, _| {})
            .unwrap()
            .motions
            .remove(0)
    };
    let a = run(0.5, 7, 1);
    assert_eq!(a.local_rotations, run(0.5, 7, 1).local_rotations, "η > 0 is still deterministic per seed");
    assert_ne!(a.local_rotations, run(0.0, 7, 1).local_rotations);
    // A regressor package runs through the same windowing (deterministic, no PC).
    let p = ModelPackage::open(&data("tiny-regressor")).unwrap();
    let mut e = Engine::new(p, &EngineOptions::default()).unwrap();
    let r = sample_sequence(&mut e, &input, &OfflineOptions { latency: 10, seed: 0, ..Default::default() }, |_, _| {})
        .unwrap();
    assert_eq!(r.motions[0].frames(), 120);
    assert!(!r.used_pc);
}

#[test]
fn guidance_zero_is_the_unconditional_model_and_temperature_zero_removes_diversity() {
    use hmd2_infer::{Engine, EngineOptions};
    let (poses, points) = walk(120, 14);
    let input =
        OfflineInput { T_world_head: &poses, points: Some(&points), image: None, offsets: None, height_m: None };
    let run = |o: EngineOptions| {
        let mut e = Engine::new(tiny(), &EngineOptions { samples: 2, ..o }).unwrap();
        let out =
            sample_sequence(&mut e, &input, &OfflineOptions { latency: 30, seed: 3, ..Default::default() }, |_, _| {})
                .unwrap();
        (out.motions, e.timings().denoiser_calls)
    };
    let (plain, plain_calls) = run(EngineOptions::default());
    let (no_pc, _) = run(EngineOptions { use_pc: false, ..Default::default() });
    let (w0, w0_calls) = run(EngineOptions { guidance: Some(0.0), ..Default::default() });
    let (w1, _) = run(EngineOptions { guidance: Some(1.0), ..Default::default() });
    let (w3, _) = run(EngineOptions { guidance: Some(3.0), ..Default::default() });
    let max_diff = |a: &[hmd2_core::Motion], b: &[hmd2_core::Motion]| {
        a.iter()
            .zip(b)
            .flat_map(|(x, y)| x.local_rotations.iter().zip(&y.local_rotations).map(|(p, q)| (*p - *q).length()))
            .fold(0.0f32, f32::max)
    };
    assert_eq!(max_diff(&plain, &w1), 0.0, "w = 1 is plain conditional sampling");
    assert!(max_diff(&w0, &no_pc) < 1e-4, "w = 0 is the unconditional model: {}", max_diff(&w0, &no_pc));
    assert!(max_diff(&plain, &no_pc) > 1e-3, "the PC condition changes the tiny model's output");
    assert!(max_diff(&w3, &plain) > 1e-3, "w = 3 extrapolates away from w = 1");
    assert_eq!(w0_calls, 2 * plain_calls, "guidance costs a second denoiser call per step");

    let (cold, _) = run(EngineOptions { temperature: Some(0.0), ..Default::default() });
    assert_eq!(max_diff(&cold[..1], &cold[1..]), 0.0, "τ = 0 with η = 0: every sample is the same");
    assert!(max_diff(&plain[..1], &plain[1..]) > 1e-3, "τ = 1: samples differ");
}

#[test]
fn errors_say_who_is_at_fault() {
    use hmd2_infer::{Engine, EngineOptions, InferError};
    let e = Engine::new(tiny(), &EngineOptions { samples: 0, ..Default::default() }).unwrap_err();
    assert!(matches!(&e, InferError::InvalidArgument { what, .. } if what.contains("samples")), "{e:?}");
    let mut engine = engine(1);
    let input = OfflineInput { T_world_head: &[], points: None, image: None, offsets: None, height_m: None };
    let e = sample_sequence(&mut engine, &input, &OfflineOptions::default(), |_, _| {}).unwrap_err();
    assert!(matches!(e, InferError::InvalidArgument { .. }), "{e:?}");
    let e = Tracker::new(engine, TrackerConfig { max_gap_s: 0.0, ..Default::default() }).unwrap_err();
    assert!(matches!(&e, InferError::InvalidArgument { why, .. } if why.contains("max_gap_s")), "{e:?}");
}

#[test]
fn the_pc_threads_error_comes_back_with_its_source() {
    use hmd2_infer::sampler::sample_sequence_single_thread;
    use hmd2_infer::InferError;
    let (poses, mut points) = walk(600, 15);
    points[3] = Vec3::new(f32::NAN, 0.0, 1.0);
    let input =
        OfflineInput { T_world_head: &poses, points: Some(&points), image: None, offsets: None, height_m: None };
    let o = OfflineOptions { latency: 10, ..Default::default() };
    // More than one chunk of frames: the PC features come from the worker thread.
    let e = sample_sequence(&mut engine(1), &input, &o, |_, _| {}).unwrap_err();
    match &e {
        InferError::Worker { source } => assert!(matches!(**source, InferError::Voxel(_)), "{source:?}"),
        other => panic!("expected the worker's error, got {other:?}"),
    }
    assert!(std::error::Error::source(&e).is_some());
    // Inline, the same problem is the voxel error itself.
    let e = sample_sequence_single_thread(&mut engine(1), &input, &o, |_, _| {}).unwrap_err();
    assert!(matches!(e, InferError::Voxel(_)), "{e:?}");
}

#[test]
fn the_tracker_estimates_the_stature_from_the_points_and_counts_skeleton_changes() {
    runtime();
    let (poses, points) = walk(900, 5);
    let mut t =
        hmd2_infer::Tracker::new(engine(1), hmd2_infer::TrackerConfig { latency: Some(10), ..Default::default() })
            .unwrap();
    assert_eq!(t.stature().source, hmd2_infer::StatureSource::Default);
    assert_eq!(t.skeleton_version(), 0);
    let reader = t.pose_reader();
    t.add_points(&points);
    for s in samples(&poses) {
        t.push(s).unwrap();
    }
    t.flush().unwrap();
    // The walk's head is at a known height above the building's floor: an estimate is adopted.
    let st = t.stature().clone();
    assert_eq!(st.source, hmd2_infer::StatureSource::Points, "{st:?}");
    assert!(t.skeleton_version() >= 1);
    assert_eq!(reader.skeleton_version(), t.skeleton_version());
    assert_eq!(reader.stature(), st);
    let offline = hmd2_infer::stature::estimate(
        t.skeleton(),
        &poses,
        Some(&points),
        &hmd2_infer::stature::StatureConfig::default(),
    )
    .unwrap();
    assert!((offline.stature_m - st.stature_m).abs() < 0.02, "{offline:?} vs {st:?}");
    let expect = hmd2_infer::stature::stature_of(t.skeleton(), t.offsets()).unwrap();
    assert!((expect - st.stature_m).abs() < 1e-3);
    // A stature given by the caller fixes the skeleton.
    let t2 =
        hmd2_infer::Tracker::new(engine(1), hmd2_infer::TrackerConfig { height_m: Some(1.8), ..Default::default() })
            .unwrap();
    assert_eq!((t2.stature().source, t2.stature().stature_m), (hmd2_infer::StatureSource::Override, 1.8));
}
