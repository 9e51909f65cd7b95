//! `hmd2 golden --out DIR`: writes the golden files of hmd2-core's definitions.

use std::path::PathBuf;

use anyhow::Context;

#[derive(clap::Args)]
pub struct GoldenArgs {
    /// Output folder (the committed copy lives in `tests/golden/`).
    #[arg(long, default_value = "tests/golden")]
    out: PathBuf,
}

pub fn run(args: &GoldenArgs) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    for (name, value) in hmd2_core::golden::all_cases()? {
        let path = args.out.join(format!("{name}.json"));
        let text = serde_json::to_string_pretty(&value)?;
        std::fs::write(&path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
