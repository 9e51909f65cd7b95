//! PNG plots of a report (plotters, bitmap backend). Text needs a TTF font: DejaVu Sans from
//! Debian's `fonts-dejavu-core` (`HMD2_PLOT_FONT` overrides the path); without one the plots are
//! skipped ([`write_all`] returns `false`).
//!
//! Plots: `mpjpe_per_content.png` (MPJPE per content, sorted by the first model), with sweeps
//! `error_vs_latency.png` and `error_vs_steps.png`, and `per_frame_error.png` (sample 0 of each
//! model on the longest sequence).

use std::path::Path;

use plotters::prelude::*;

use crate::error::{EvalError, Result};
use crate::report::Report;
use crate::run::ModelRun;
use crate::sequences::EvalSequence;

const FONT_PATHS: [&str; 2] =
    ["/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf", "/usr/share/fonts/truetype/dejavu/DejaVuSansCondensed.ttf"];

fn register_font() -> bool {
    let path = std::env::var("HMD2_PLOT_FONT")
        .ok()
        .or_else(|| FONT_PATHS.iter().find(|p| Path::new(p).is_file()).map(|s| s.to_string()));
    let Some(bytes) = path.and_then(|p| std::fs::read(p).ok()) else { return false };
    // plotters keeps the font for the life of the process.
    plotters::style::register_font("sans-serif", FontStyle::Normal, Box::leak(bytes.into_boxed_slice())).is_ok()
}

type PlotResult = Result<(), Box<dyn std::error::Error>>;

const COLORS: [RGBColor; 4] =
    [RGBColor(31, 119, 180), RGBColor(255, 127, 14), RGBColor(44, 160, 44), RGBColor(214, 39, 40)];

/// Bars for the first series (sorted order given by `labels`), the other series as markers.
fn bars(path: &Path, title: &str, labels: &[String], series: &[(String, Vec<f64>)]) -> PlotResult {
    // Wide enough for ~30 short horizontal labels (rotated labels clip in plotters' mesh).
    let root = BitMapBackend::new(path, (1700, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let max = series.iter().flat_map(|(_, v)| v.iter().copied()).fold(0.0f64, f64::max) * 1.15 + 1e-6;
    let n = labels.len();
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        // Segments of an integer range include both ends: 0..n−1 gives n bars.
        .build_cartesian_2d((0..n.saturating_sub(1)).into_segmented(), 0f64..max)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n.max(1))
        .x_label_formatter(&|x| match x {
            SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => labels.get(*i).cloned().unwrap_or_default(),
            SegmentValue::Last => String::new(),
        })
        .x_label_style(("sans-serif", 11))
        .y_desc("MPJPE (cm)")
        .draw()?;
    for (s, (name, values)) in series.iter().enumerate() {
        let c = COLORS[s % COLORS.len()];
        if s == 0 {
            chart
                .draw_series(values.iter().enumerate().map(|(i, &v)| {
                    let mut r =
                        Rectangle::new([(SegmentValue::Exact(i), 0.0), (SegmentValue::Exact(i + 1), v)], c.filled());
                    r.set_margin(0, 0, 6, 6);
                    r
                }))?
                .label(name.clone())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], c.filled()));
        } else {
            chart
                .draw_series(
                    values.iter().enumerate().map(|(i, &v)| Circle::new((SegmentValue::CenterOf(i), v), 6, c.filled())),
                )?
                .label(name.clone())
                .legend(move |(x, y)| Circle::new((x + 5, y), 5, c.filled()));
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

fn lines(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[(String, Vec<(f64, f64)>)],
    log_x: bool,
) -> PlotResult {
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let xs = series.iter().flat_map(|(_, v)| v.iter().map(|p| p.0));
    let (xmin, xmax) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    let ymax = series.iter().flat_map(|(_, v)| v.iter().map(|p| p.1)).fold(0.0f64, f64::max) * 1.1 + 1e-6;
    let tx = |x: f64| if log_x { x.max(1e-9).log10() } else { x };
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(tx(xmin)..tx(xmax) + 1e-6, 0f64..ymax)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|x| if log_x { format!("{:.0}", 10f64.powf(*x)) } else { format!("{x:.0}") })
        .draw()?;
    for (s, (name, pts)) in series.iter().enumerate() {
        let c = COLORS[s % COLORS.len()];
        chart
            .draw_series(LineSeries::new(pts.iter().map(|&(x, y)| (tx(x), y)), c.stroke_width(2)))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
        chart.draw_series(pts.iter().map(|&(x, y)| Circle::new((tx(x), y), 4, c.filled())))?;
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}

/// Writes the PNG plots of a report into `dir`; `Ok(false)` when no font was found and the plots
/// were skipped. `seqs` and `runs` are the ones the report was built from.
pub fn write_all(dir: &Path, r: &Report, seqs: &[EvalSequence], runs: &[ModelRun]) -> Result<bool> {
    if !register_font() {
        return Ok(false);
    }
    let go = |res: PlotResult, name: &str| {
        res.map_err(|e| EvalError::Plot { plot: name.to_string(), detail: e.to_string() })
    };
    if let Some(first) = r.models.first() {
        let mut contents: Vec<(String, f64)> =
            first.per_content.iter().map(|(k, v)| (k.clone(), v["mpjpe_cm"].mean)).collect();
        contents.sort_by(|a, b| a.1.total_cmp(&b.1));
        let labels: Vec<String> = contents.iter().map(|(k, _)| k.clone()).collect();
        let short: Vec<String> = labels
            .iter()
            .map(|l| {
                l.replace("dataset-1_", "1:")
                    .replace("dataset-2_", "2:")
                    .replace("raise-up-", "raise-")
                    .replace("-hand", "")
            })
            .collect();
        let series: Vec<(String, Vec<f64>)> = r
            .models
            .iter()
            .map(|m| {
                (
                    m.name.clone(),
                    labels.iter().map(|l| m.per_content.get(l).map_or(0.0, |v| v["mpjpe_cm"].mean)).collect(),
                )
            })
            .collect();
        go(
            bars(&dir.join("mpjpe_per_content.png"), "MPJPE per content (activity), sorted", &short, &series),
            "per content",
        )?;
    }
    for (name, file, x_desc) in
        [("latency", "error_vs_latency.png", "latency h (frames)"), ("steps", "error_vs_steps.png", "DDIM steps S")]
    {
        if let Some(points) = r.sweeps.get(name) {
            let get = |k: &str| {
                points.iter().map(|p| (p.value as f64, p.metrics.get(k).map_or(0.0, |v| v.mean))).collect::<Vec<_>>()
            };
            let series = vec![("MPJPE".to_string(), get("mpjpe_cm")), ("Hand PE".to_string(), get("hand_pe_cm"))];
            go(lines(&dir.join(file), &format!("Error vs {name}"), x_desc, "cm", &series, true), name)?;
        }
    }
    // Per-frame error of the longest sequence, sample 0 of each model.
    if let Some((i, s)) = seqs.iter().enumerate().max_by_key(|(_, s)| s.T_world_head.len()) {
        let series: Vec<(String, Vec<(f64, f64)>)> = runs
            .iter()
            .map(|run| {
                let e = &run.stats[0][i].per_frame_mpjpe_cm;
                (run.name.clone(), e.iter().enumerate().map(|(f, &v)| (f as f64 / 60.0, v as f64)).collect())
            })
            .collect();
        go(
            lines(
                &dir.join("per_frame_error.png"),
                &format!("Per-frame MPJPE: {}", s.name),
                "time (s)",
                "MPJPE (cm)",
                &series,
                false,
            ),
            "trace",
        )?;
    }
    Ok(true)
}
