//! Builds a small training dataset from BVH mocap and prints what was written.
//!
//! ```text
//! cargo run -p hmd2-data --example build_dataset -- ../shared/data/bandai-namco/dataset-2 /tmp/hmd2-data 8
//! ```
//! Arguments: the mocap folder, the output folder, and optionally how many clips (default 4).

use std::path::PathBuf;

use hmd2_data::{build_dataset, DatasetOptions, Progress};

/// Prints each stage's progress as a percentage on stderr and the builder's lines on stdout.
struct Percent {
    label: String,
    total: usize,
    done: usize,
}

impl Progress for Percent {
    fn begin(&mut self, label: &str, total: usize) {
        (self.label, self.total, self.done) = (label.to_string(), total, 0);
    }
    fn advance(&mut self) {
        self.done += 1;
        eprint!("\r{}: {:3.0} %", self.label, 100.0 * self.done as f64 / self.total.max(1) as f64);
    }
    fn finish(&mut self) {
        eprintln!();
    }
    fn info(&mut self, line: &str) {
        println!("{line}");
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (Some(bvh), Some(out)) = (args.next(), args.next()) else {
        eprintln!("usage: build_dataset <mocap folder> <output folder> [clips]");
        std::process::exit(2);
    };
    let mut options = DatasetOptions::new(PathBuf::from(bvh), PathBuf::from(out));
    options.limit = Some(args.next().map(|n| n.parse()).transpose()?.unwrap_or(4));
    options.trajectory_noise = true;
    let summary = build_dataset(&options, &mut Percent { label: String::new(), total: 0, done: 0 })?;
    for s in &summary.sequences {
        println!(
            "{}: {} ({}), {} frames at 60 Hz, floor at {:.3} m",
            s.name, s.content, s.style, s.frames_60hz, s.floor_z_world
        );
    }
    for t in &summary.tensors {
        println!("{}: {} windows of {} frames in {}", t.split, t.windows, t.window, t.dir.display());
    }
    Ok(())
}
