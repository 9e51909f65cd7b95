//! `--max-*`: the input limits of docs/design.md §8 (`hmd2_core::io::limits`), one option each,
//! for every subcommand. Unset options keep the library's defaults.

use clap::Args;
use hmd2_core::io::limits::{set_limits, Limits};

/// Options that raise (or lower) the input limits.
#[derive(Args, Debug, Clone, Default)]
#[command(next_help_heading = "Input limits (docs/design.md §8)")]
pub(crate) struct LimitArgs {
    /// Most frames of a motion file (BVH, MVNX, npz, glTF) [default: 10000000]
    #[arg(long, global = true, value_name = "N")]
    max_frames: Option<usize>,
    /// Most joints of a skeleton read from a file [default: 1000]
    #[arg(long, global = true, value_name = "N")]
    max_joints: Option<usize>,
    /// Most channels of one BVH frame [default: 6000]
    #[arg(long, global = true, value_name = "N")]
    max_channels: Option<usize>,
    /// Most points of a SLAM point file [default: 50000000]
    #[arg(long, global = true, value_name = "N")]
    max_points: Option<usize>,
    /// Most bytes of one line of a CSV or BVH file, decompressed [default: 1048576]
    #[arg(long, global = true, value_name = "BYTES")]
    max_line_bytes: Option<usize>,
    /// Most samples one inference may ask for (`--samples`) [default: 100]
    #[arg(long, global = true, value_name = "K")]
    max_samples: Option<usize>,
    /// Points farther than this from the origin are dropped as outliers (m) [default: 100000]
    #[arg(long, global = true, value_name = "M")]
    max_point_distance_m: Option<f32>,
    /// Longest gap between two trajectory rows (s) [default: 60]
    #[arg(long, global = true, value_name = "S")]
    max_gap_s: Option<f64>,
    /// Longest span of a trajectory, first row to last (s) [default: 86400]
    #[arg(long, global = true, value_name = "S")]
    max_span_s: Option<f64>,
    /// Lowest median rate of a trajectory (Hz) [default: 5]
    #[arg(long, global = true, value_name = "HZ")]
    min_median_rate_hz: Option<f64>,
}

impl LimitArgs {
    /// The limits these options give.
    pub(crate) fn limits(&self) -> Limits {
        let mut l = Limits::default();
        macro_rules! set {
            ($($field:ident).+ <- $opt:ident) => {
                if let Some(v) = self.$opt {
                    l.$($field).+ = v;
                }
            };
        }
        set!(max_frames <- max_frames);
        set!(max_joints <- max_joints);
        set!(max_channels <- max_channels);
        set!(max_points <- max_points);
        set!(max_line_bytes <- max_line_bytes);
        set!(max_samples <- max_samples);
        set!(max_point_distance_m <- max_point_distance_m);
        set!(trajectory.max_gap_s <- max_gap_s);
        set!(trajectory.max_span_s <- max_span_s);
        set!(trajectory.min_median_rate_hz <- min_median_rate_hz);
        l
    }

    /// Puts the limits in force for this process.
    pub(crate) fn apply(&self) {
        set_limits(self.limits());
    }
}
