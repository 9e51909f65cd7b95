//! Reads a recording folder (an Aria MPS output, a Nymeria sequence or an `hmd2 dataset` folder),
//! resamples its head trajectory to the engine's 60 Hz and prints what it holds.
//!
//! `cargo run -p hmd2-core --example read_aria -- ../shared/data/aria-mps-sample`
#![allow(non_snake_case)]

use std::path::Path;

use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::{features, Sequence, ENGINE_FPS};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).ok_or("usage: read_aria SEQUENCE_DIR")?;
    let seq = Sequence::load(Path::new(&dir))?;
    let t = &seq.trajectory;
    println!("{}: trajectory {}", seq.name, seq.paths.trajectory.display());
    println!("  {} device poses over {:.2} s ({:.0} Hz)", t.len(), t.duration_s(), t.rate_hz());

    let (times_s, T_world_head) = seq.T_world_head_at(ENGINE_FPS)?;
    let (first, last) = (T_world_head[0], T_world_head[T_world_head.len() - 1]);
    println!("  {} head poses at {ENGINE_FPS} Hz, {:.2} s", T_world_head.len(), times_s[times_s.len() - 1]);
    println!(
        "  head from {:.2?} to {:.2?} m, walked {:.2} m (straight line), heading {:.0}° → {:.0}°",
        first.translation.to_array(),
        last.translation.to_array(),
        (last.translation - first.translation).truncate().length(),
        features::yaw(first.rotation).to_degrees(),
        features::yaw(last.rotation).to_degrees(),
    );

    match &seq.points {
        Some(points) => {
            let kept = points.filtered(ConfidenceFilter::default());
            println!("  {} SLAM points, {} pass the default confidence filter", points.len(), kept.len());
        }
        None => println!("  no SLAM points"),
    }
    match &seq.body {
        Some(body) => println!(
            "  ground truth: {} frames at {} Hz on skeleton `{}` ({} joints)",
            body.frames(),
            body.fps,
            body.skeleton.name,
            body.joints()
        ),
        None => println!("  no ground-truth body"),
    }
    Ok(())
}
