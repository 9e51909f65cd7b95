//! Measures the stature estimate's calibration ([`hmd2_infer::stature::STANDING_RATIO`]): over
//! training sequences, the 90th-percentile upright head height above the floor in the points
//! divided by the ground-truth skeleton's straight head height; prints its median and spread
//! (1.4826 · MAD).
//!
//! `cargo run --release -p hmd2-eval --example stature_calibration -- data/bandai-v2 [N]`
//! (N training sequences spread over contents, default 400).

use hmd2_infer::stature::{self, StatureConfig, StatureSource};
use rayon::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let data = args.get(1).map(String::as_str).unwrap_or("data/bandai-v2");
    let n: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(400);
    let root = std::path::Path::new(data);
    let (dir, mut names) = hmd2_eval::sequences::split_names(root, None, "train")?;
    if !root.join("split.json").is_file() {
        // A dataset still being built has no split file yet: the v2 rule by style.
        names.retain(|n| {
            hmd2_eval::sequences::label_of(&dir.join(n), "style")
                .is_some_and(|s| hmd2_data::SplitVersion::V2.split_of(&s) == "train")
        });
    }
    names.sort();
    let names = hmd2_eval::sequences::spread_by_content(&dir, names, n);
    // Ratio 1 and no range: the estimate's head height is the raw measurement.
    let raw = StatureConfig { standing_ratio: 1.0, range_m: (0.0, 100.0), ..Default::default() };
    let ratios: Vec<f32> = names
        .par_iter()
        .filter_map(|name| {
            let s = hmd2_eval::sequences::load_sequence(&dir.join(name)).ok()?;
            let e = stature::estimate(&s.gt.skeleton, &s.T_world_head, Some(&s.points), &raw).ok()?;
            let straight = stature::straight_head_height(&s.gt.skeleton, &s.gt.offsets).ok()?;
            (e.source == StatureSource::Points).then(|| e.head_height_m.unwrap_or(0.0) / straight)
        })
        .collect();
    let median = hmd2_core::metrics::percentile(&ratios, 50.0);
    let dev: Vec<f32> = ratios.iter().map(|r| (r - median).abs()).collect();
    let mad = hmd2_core::metrics::percentile(&dev, 50.0);
    println!(
        "{} of {} training sequences with an estimate: standing ratio median {median:.4}, spread (1.4826·MAD) {:.4}, \
         5th–95th percentile {:.4}–{:.4}",
        ratios.len(),
        names.len(),
        1.4826 * mad,
        hmd2_core::metrics::percentile(&ratios, 5.0),
        hmd2_core::metrics::percentile(&ratios, 95.0)
    );
    Ok(())
}
