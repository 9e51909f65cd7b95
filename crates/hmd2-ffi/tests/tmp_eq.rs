mod common;
use common::*;
use hmd2_ffi::*;
use hmd2_infer::tracker::{HeadSample, Tracker, TrackerConfig};
use hmd2_infer::{Engine, EngineOptions, ModelPackage};
#[test]
fn eq() {
    let (poses, points) = walk(400, 3);
    let live = LiveTracker::new(&tiny(), &LiveConfig { latency: Some(10), ..Default::default() }).unwrap();
    live.push_points(points.clone()).unwrap();
    for (i, p) in poses.iter().enumerate() {
        live.push_head_pose(i as i64 * 1_000_000_000 / 60, *p, 1.0).unwrap();
    }
    live.flush().unwrap();
    let engine = Engine::new(ModelPackage::open(&tiny()).unwrap(), &EngineOptions::default()).unwrap();
    let mut tr = Tracker::new(engine, TrackerConfig { latency: Some(10), ..Default::default() }).unwrap();
    tr.add_points(&points);
    let mut bodies = Vec::new();
    for (i, p) in poses.iter().enumerate() {
        let t_ns = i as i64 * 1_000_000_000 / 60;
        tr.push(HeadSample { time_s: t_ns as f64 * 1e-9, T_world_device: *p, quality: 1.0, image_embedding: None })
            .unwrap();
        tr.drain_into(&mut bodies);
    }
    tr.flush().unwrap();
    tr.drain_into(&mut bodies);
    eprintln!(
        "direct version {} stature {:?}; live gen {} height {}",
        tr.skeleton_version(),
        tr.stature(),
        live.skeleton_generation(),
        live.body_height()
    );
    let mut out = vec![Hmd2JointLocation::default(); 23];
    let mut worst = 0.0f32;
    let mut first = None;
    for (i, b) in bodies.iter().enumerate() {
        live.next_frame(Hmd2JointSet::Native, &mut out).unwrap().unwrap();
        for (k, g) in b.T_world_joint.iter().enumerate() {
            let d = out[k].pose.to_iso().translation.distance((y_up() * *g).translation);
            if d > 1e-5 && first.is_none() {
                first = Some((i, k, d));
            }
            worst = worst.max(d);
        }
    }
    eprintln!("{} frames worst {worst} first {first:?}", bodies.len());
}
