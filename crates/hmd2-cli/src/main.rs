//! `hmd2`: the command-line tool. Each subcommand lives in its own module.

use clap::{Parser, Subcommand};

mod dataset;
mod golden;
mod inspect;
mod voxelize;

/// hmd2 — full-body motion from the head trajectory and SLAM points of AR glasses.
#[derive(Parser)]
#[command(name = "hmd2", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print what a sequence folder or a data file holds.
    Inspect(inspect::InspectArgs),
    /// Write the golden files (rotations, FK, stitching, head features) that the Python side checks.
    Golden(golden::GoldenArgs),
    /// Build HMD-like training sequences (trajectory, SLAM points, body) and tensors from mocap.
    Dataset(dataset::DatasetArgs),
    /// Compute the environment feature (10×10×10 distance grids) of every 60 Hz frame of a sequence.
    Voxelize(voxelize::VoxelizeArgs),
    /// Run the shipped model on the shipped sample (needs a model package).
    Demo,
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match &cli.command {
        Command::Inspect(a) => inspect::run(a),
        Command::Golden(a) => golden::run(a),
        Command::Dataset(a) => dataset::run(a),
        Command::Voxelize(a) => voxelize::run(a),
        Command::Demo => {
            println!(
                "hmd2 demo: no model package is shipped yet (models/ is empty); it lands with the inference issue."
            );
            println!("Meanwhile: hmd2 inspect ../shared/data/aria-mps-sample");
            Ok(())
        }
    }
}
