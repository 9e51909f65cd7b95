//! `hmd2 inspect PATH`: what a sequence folder or a data file holds.

use std::path::{Path, PathBuf};

use anyhow::Context;
use hmd2_core::io::aria::{self, ConfidenceFilter};
use hmd2_core::{Motion, Sequence};

#[derive(clap::Args)]
pub struct InspectArgs {
    /// A sequence folder (Nymeria, Aria MPS, `hmd2 dataset` output) or a file
    /// (`closed_loop_trajectory.csv`, `*_points.csv.gz`, `.bvh[.gz]`, `.mvnx`, `xdata.npz`).
    path: PathBuf,
    /// Confidence filter: keep points with inv_dist_std below this (1/m).
    #[arg(long, default_value_t = ConfidenceFilter::default().max_inv_dist_std)]
    max_inv_dist_std: f32,
    /// Confidence filter: keep points with dist_std below this (m).
    #[arg(long, default_value_t = ConfidenceFilter::default().max_dist_std)]
    max_dist_std: f32,
}

pub fn run(args: &InspectArgs) -> anyhow::Result<()> {
    let filter = ConfidenceFilter { max_inv_dist_std: args.max_inv_dist_std, max_dist_std: args.max_dist_std };
    let p = &args.path;
    if p.is_dir() {
        let paths = Sequence::locate(p)?;
        println!("sequence {}", p.display());
        print_trajectory(&paths.trajectory)?;
        match &paths.points {
            Some(pp) => print_points(pp, filter)?,
            None => println!("points: none found"),
        }
        match &paths.body {
            Some(b) => print_body(b, &hmd2_core::io::read_body(b)?),
            None => println!("body: none (no body/xdata.npz or body/body.bvh)"),
        }
        return Ok(());
    }
    let name = p.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
    if name.contains("trajectory") && (name.ends_with(".csv") || name.ends_with(".csv.gz")) {
        print_trajectory(p)
    } else if name.ends_with(".csv") || name.ends_with(".csv.gz") {
        print_points(p, filter)
    } else {
        let motion = hmd2_core::io::read_body(p).with_context(|| format!("reading {}", p.display()))?;
        print_body(p, &motion);
        Ok(())
    }
}

fn print_trajectory(path: &Path) -> anyhow::Result<()> {
    let t = aria::read_trajectory(path)?;
    println!("trajectory: {}", path.display());
    println!("  poses: {}", t.len());
    println!("  duration: {:.3} s", t.duration_s());
    println!("  rate: {:.1} Hz", t.rate_hz());
    let low = t.quality_score.iter().filter(|&&q| q < 0.5).count();
    println!("  quality_score < 0.5: {low} poses");
    Ok(())
}

fn print_points(path: &Path, filter: ConfidenceFilter) -> anyhow::Result<()> {
    let (pc, dropped) = aria::read_points_counted(path)?;
    if let Some(w) = dropped.warning(path) {
        eprintln!("{w}");
    }
    let kept = pc.filtered(filter).len();
    println!("points: {}", path.display());
    println!("  raw points: {}", pc.len());
    println!(
        "  after confidence filter (inv_dist_std < {}, dist_std < {}): {kept}",
        filter.max_inv_dist_std, filter.max_dist_std
    );
    Ok(())
}

fn print_body(path: &Path, m: &Motion) {
    println!("body: {}", path.display());
    println!("  skeleton: {} ({} joints)", m.skeleton.name, m.joints());
    println!("  frames: {} at {:.3} fps ({:.3} s)", m.frames(), m.fps, m.duration_s());
    let names: Vec<String> = m
        .skeleton
        .joints
        .iter()
        .map(|j| match j.parent {
            Some(p) => format!("{} <- {}", j.name, m.skeleton.joints[p].name),
            None => format!("{} (root)", j.name),
        })
        .collect();
    println!("  joints: {}", names.join(", "));
}
