//! `hmd2`: the command-line tool. Each subcommand lives in its own module.

// The argument structs' doc comments are clap's `--help` text, written for a terminal
// (`<joint>`, `[x,y,z]`), not rustdoc markdown.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

use clap::{Parser, Subcommand};

mod bench;
mod dataset;
mod demo;
mod eval;
mod golden;
mod infer;
mod inspect;
mod limits;
mod retarget;
mod voxelize;

/// hmd2 — full-body motion from the head trajectory and SLAM points of AR glasses.
#[derive(Parser)]
#[command(name = "hmd2", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    limits: limits::LimitArgs,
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
    /// Reconstruct the body of a whole recording with a model package (.glb, .bvh or .npz).
    Infer(infer::InferArgs),
    /// Run the shipped model on the shipped sample and write a .glb plus a short summary.
    Demo(demo::DemoArgs),
    /// Evaluate models on a split as the paper does: report.json, report.md and plots.
    Eval(eval::EvalArgs),
    /// Engine latency/throughput (streaming h=10, offline h=180) and PyTorch eager side by side.
    Bench(bench::BenchArgs),
    /// Map a body motion onto another skeleton (matched by name and topology) and write a BVH.
    Retarget(retarget::RetargetArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    cli.limits.apply();
    use_venv_onnxruntime()?;
    match &cli.command {
        Command::Inspect(a) => inspect::run(a),
        Command::Golden(a) => golden::run(a),
        Command::Dataset(a) => dataset::run(a),
        Command::Voxelize(a) => voxelize::run(a),
        Command::Infer(a) => infer::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Retarget(a) => retarget::run(a),
    }
}

/// Points the engine at ONNX Runtime when `ORT_DYLIB_PATH` is not set: the `.venv` that
/// `make venv` makes in the checkout, found upward from the current directory or the executable.
/// (The library never searches; without either it reports how to configure the runtime.)
fn use_venv_onnxruntime() -> anyhow::Result<()> {
    if std::env::var_os(hmd2_infer::runtime::ORT_DYLIB_ENV).is_some_and(|v| !v.is_empty()) {
        return Ok(());
    }
    let exe_dir = std::env::current_exe().ok().and_then(|e| e.parent().map(std::path::Path::to_path_buf));
    let starts = [std::env::current_dir().ok(), exe_dir];
    let found = starts
        .iter()
        .flatten()
        .flat_map(|d| d.ancestors())
        .find_map(|d| hmd2_infer::runtime::find_in_venv(&d.join(".venv")));
    if let Some(lib) = found {
        hmd2_infer::runtime::set_library_path(lib)?;
    }
    Ok(())
}
