//! Evaluates model packages on a split of a `hmd2 dataset` output and prints each model's
//! overall MPJPE, then writes the report folder.
//!
//! ```text
//! cargo run -p hmd2-eval --example evaluate_models -- /tmp/hmd2-data /tmp/hmd2-report models/hmd2 models/head-regressor
//! ```
//! Arguments: the dataset folder, the report folder, one or more model packages. Run it from
//! the repository root so that `models/motion-encoder` (FID, Diversity) is found; ONNX Runtime
//! comes from `ORT_DYLIB_PATH`.

use std::path::PathBuf;

use hmd2_eval::{evaluate, write_report, EvalConfig, Progress};

/// Prints the evaluation's lines and warnings.
struct Lines;

impl Progress for Lines {
    fn info(&mut self, line: &str) {
        println!("{line}");
    }
    fn warn(&mut self, line: &str) {
        eprintln!("warning: {line}");
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        eprintln!("usage: evaluate_models <dataset folder> <report folder> <model package>...");
        std::process::exit(2);
    }
    let mut config = EvalConfig::new(&args[0], args[2..].iter().map(PathBuf::from).collect());
    config.samples = 2;
    config.limit = Some(8);
    config.command = std::env::args().collect::<Vec<_>>().join(" ");
    let evaluation = evaluate(&config, &mut Lines)?;
    for m in &evaluation.report.models {
        let mpjpe = &m.overall["mpjpe_cm"];
        println!("{}: MPJPE {:.2} ± {:.2} cm over {} sequences", m.name, mpjpe.mean, mpjpe.std, m.per_sequence.len());
    }
    write_report(args[1].as_ref(), &evaluation, &mut Lines)?;
    println!("wrote {}/report.json and report.md", args[1]);
    Ok(())
}
