//! Project Aria MPS outputs (docs/design.md §3.1), read as `projectaria_tools` reads them.
//!
//! - `closed_loop_trajectory.csv`: columns by name (extra columns ignored); pose
//!   `T_world_device` with quaternion **xyzw** (`qx_world_device … qw_world_device`).
//! - `semidense_points.csv.gz` or the older `global_points.csv.gz`: `px_world, py_world, pz_world,
//!   inv_dist_std, dist_std`; [`ConfidenceFilter`] keeps `inv_dist_std < 0.001 && dist_std < 0.05`
//!   by default (projectaria_tools' `filter_points_from_confidence`).
//! - MPS folders: `slam/` (current) or `trajectory/` (older).

use std::io::Read;
use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::error::{Error, ErrorKind, Location, Result};
use crate::io::limits::{limits, Limits, LineLimited};
use crate::io::open_maybe_gz;
use crate::transform::Iso3;

/// A device trajectory from `closed_loop_trajectory.csv`.
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)]
pub struct Trajectory {
    /// `tracking_timestamp_us`, strictly increasing.
    pub timestamps_us: Vec<i64>,
    /// `T_world_device` per row.
    pub T_world_device: Vec<Iso3>,
    /// `quality_score` per row (1.0 where the column is absent).
    pub quality_score: Vec<f32>,
    /// `gravity_{x,y,z}_world` per row (m/s²; `(0, 0, −9.81)` for a Z-up world), if present.
    pub gravity_world: Option<Vec<Vec3>>,
}

impl Trajectory {
    /// Number of poses.
    pub fn len(&self) -> usize {
        self.timestamps_us.len()
    }

    /// Whether there is no pose.
    pub fn is_empty(&self) -> bool {
        self.timestamps_us.is_empty()
    }

    /// Seconds since the first sample.
    pub fn times_s(&self) -> Vec<f64> {
        // In 128 bits: timestamps anywhere in i64 never overflow (±9e18 once printed a negative
        // duration).
        let t0 = self.timestamps_us.first().copied().unwrap_or(0) as i128;
        self.timestamps_us.iter().map(|&t| (t as i128 - t0) as f64 * 1e-6).collect()
    }

    /// Seconds from the first sample to the last (0 with fewer than two).
    pub fn duration_s(&self) -> f64 {
        match (self.timestamps_us.first(), self.timestamps_us.last()) {
            (Some(&a), Some(&b)) => (b as i128 - a as i128) as f64 * 1e-6,
            _ => 0.0,
        }
    }

    /// Mean sample rate (Hz).
    pub fn rate_hz(&self) -> f64 {
        if self.len() < 2 {
            0.0
        } else {
            (self.len() - 1) as f64 / self.duration_s()
        }
    }
}

/// Semi-dense SLAM points with their uncertainties (raw, unfiltered).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud {
    /// World positions (m).
    pub positions: Vec<Vec3>,
    /// Inverse-distance standard deviation (1/m).
    pub inv_dist_std: Vec<f32>,
    /// Distance standard deviation (m).
    pub dist_std: Vec<f32>,
}

/// The confidence filter; a point passes when both values are strictly below the thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConfidenceFilter {
    /// A point passes when its `inv_dist_std` (1/m) is below this.
    pub max_inv_dist_std: f32,
    /// … and its `dist_std` (m) is below this.
    pub max_dist_std: f32,
}

impl Default for ConfidenceFilter {
    /// projectaria_tools' defaults: `inv_dist_std < 0.001`, `dist_std < 0.05`.
    fn default() -> Self {
        Self { max_inv_dist_std: 0.001, max_dist_std: 0.05 }
    }
}

impl ConfidenceFilter {
    /// Keeps every point.
    pub const NONE: ConfidenceFilter =
        ConfidenceFilter { max_inv_dist_std: f32::INFINITY, max_dist_std: f32::INFINITY };

    /// Whether a point with these uncertainties passes.
    pub fn passes(&self, inv_dist_std: f32, dist_std: f32) -> bool {
        inv_dist_std < self.max_inv_dist_std && dist_std < self.max_dist_std
    }
}

impl PointCloud {
    /// Number of points (unfiltered).
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there is no point.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Positions of the points that pass `filter`.
    pub fn filtered(&self, filter: ConfidenceFilter) -> Vec<Vec3> {
        self.positions
            .iter()
            .zip(self.inv_dist_std.iter().zip(&self.dist_std))
            .filter(|(_, (&i, &d))| filter.passes(i, d))
            .map(|(p, _)| *p)
            .collect()
    }
}

/// Column lookup by header name, with errors that name the file and the column.
struct Columns {
    path: PathBuf,
    names: Vec<String>,
}

impl Columns {
    /// The header's columns; a name given twice is refused (which one would be read is a guess).
    fn new(path: &Path, headers: &csv::StringRecord) -> Result<Self> {
        // A UTF-8 byte-order mark before the first name is not part of it.
        let names: Vec<String> = headers
            .iter()
            .enumerate()
            .map(|(i, s)| if i == 0 { s.trim_start_matches('\u{feff}') } else { s }.trim().to_string())
            .collect();
        let mut seen = std::collections::HashSet::new();
        if let Some(dup) = names.iter().find(|n| !n.is_empty() && !seen.insert(n.as_str())) {
            return Err(Error::data(
                path,
                Location::Line(1),
                ErrorKind::Syntax,
                format!("column `{dup}` appears twice in the header"),
            ));
        }
        Ok(Self { path: path.to_path_buf(), names })
    }

    fn find(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    fn require(&self, name: &str) -> Result<usize> {
        self.find(name).ok_or_else(|| {
            Error::data(
                &self.path,
                Location::Field(format!("column `{name}`")),
                ErrorKind::Missing,
                "required column is absent from the header",
            )
        })
    }
}

fn csv_error(path: &Path, e: csv::Error) -> Error {
    let line = e.position().map(|p| p.line());
    let at = line.map_or(Location::Whole, Location::Line);
    match e.kind() {
        csv::ErrorKind::UnequalLengths { expected_len, len, .. } => {
            Error::data(path, at, ErrorKind::Truncated, format!("row has {len} fields, the header has {expected_len}"))
        }
        csv::ErrorKind::Io(io) => match crate::io::limits::line_too_long(io) {
            Some(l) => crate::io::limits::line_limit_error(path, &l),
            None => Error::data(path, at, ErrorKind::Truncated, format!("cannot read on: {io}")),
        },
        _ => Error::data(path, at, ErrorKind::Syntax, e.to_string()),
    }
}

fn field<T: std::str::FromStr>(path: &Path, rec: &csv::StringRecord, col: usize, name: &str) -> Result<T> {
    let line = rec.position().map_or(0, |p| p.line());
    let s = rec.get(col).unwrap_or("").trim();
    s.parse::<T>().map_err(|_| {
        Error::data(path, Location::Line(line), ErrorKind::Syntax, format!("column `{name}`: `{s}` is not a number"))
    })
}

/// `v` as the `f32` hmd2 stores, which must be finite: the check is in the target type, so `1e308`
/// (finite as f64, infinite as f32) is refused here, naming the file and the line.
fn finite(path: &Path, rec: &csv::StringRecord, v: f64, name: &str) -> Result<f32> {
    let x = v as f32;
    if x.is_finite() {
        Ok(x)
    } else {
        let line = rec.position().map_or(0, |p| p.line());
        let what = if v.is_finite() { format!("{v:e}, beyond the range of a 32-bit float") } else { v.to_string() };
        Err(Error::data(path, Location::Line(line), ErrorKind::NotFinite, format!("column `{name}` is {what}")))
    }
}

/// A CSV reader of MPS text: no quoting (MPS never quotes, and a quoted field could hold any
/// number of newlines), every line bounded by [`Limits::max_line_bytes`].
fn csv_reader<R: Read>(input: R, max_line_bytes: usize) -> csv::Reader<LineLimited<R>> {
    csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(false)
        .quoting(false)
        .from_reader(LineLimited::new(input, max_line_bytes))
}

pub use crate::io::limits::TrajectoryLimits;

/// Reads `closed_loop_trajectory.csv` (or `.csv.gz`) within the [`TrajectoryLimits`] in force
/// ([`crate::io::limits::limits`]).
pub fn read_trajectory(path: &Path) -> Result<Trajectory> {
    read_trajectory_with_limits(path, &limits().trajectory)
}

/// [`read_trajectory`] within the given limits.
pub fn read_trajectory_with_limits(path: &Path, limits: &TrajectoryLimits) -> Result<Trajectory> {
    let traj = read_trajectory_from_reader(open_maybe_gz(path)?, path)?;
    check_trajectory_limits(&traj, path, limits)?;
    Ok(traj)
}

/// Checks a trajectory's gaps, span and median rate against `limits`; errors name `path` and the
/// 1-based CSV line of the offending row (header = line 1).
pub fn check_trajectory_limits(traj: &Trajectory, path: &Path, limits: &TrajectoryLimits) -> Result<()> {
    let t = &traj.timestamps_us;
    let Some(&first) = t.first() else { return Ok(()) };
    // Differences in 128 bits: timestamps anywhere in i64 never overflow.
    let secs = |a: i64, b: i64| (b as i128 - a as i128) as f64 * 1e-6;
    let line = |i: usize| Location::Line(i as u64 + 2);
    for i in 1..t.len() {
        let gap = secs(t[i - 1], t[i]);
        if gap > limits.max_gap_s {
            return Err(Error::data(
                path,
                line(i),
                ErrorKind::Limit,
                format!(
                    "a gap of {gap:.3} s after the previous row exceeds the limit of {} s (TrajectoryLimits::max_gap_s; raise it with --max-gap-s)",
                    limits.max_gap_s
                ),
            ));
        }
        let span = secs(first, t[i]);
        if span > limits.max_span_s {
            return Err(Error::data(
                path,
                line(i),
                ErrorKind::Limit,
                format!(
                    "the trajectory spans {span:.0} s, over the limit of {} s (TrajectoryLimits::max_span_s; raise it with --max-span-s)",
                    limits.max_span_s
                ),
            ));
        }
    }
    if t.len() >= 3 {
        let mut gaps: Vec<f64> = t.windows(2).map(|w| secs(w[0], w[1])).collect();
        let mid = gaps.len() / 2;
        let median = *gaps.select_nth_unstable_by(mid, f64::total_cmp).1;
        let rate = 1.0 / median;
        if rate < limits.min_median_rate_hz {
            return Err(Error::data(
                path,
                Location::Field("tracking_timestamp_us".into()),
                ErrorKind::Limit,
                format!(
                    "median rate {rate:.3} Hz is below {} Hz (TrajectoryLimits::min_median_rate_hz; lower it with --min-median-rate-hz); are the timestamps in microseconds?",
                    limits.min_median_rate_hz
                ),
            ));
        }
    }
    Ok(())
}

/// [`read_trajectory`] from any reader of CSV text (already decompressed); `path` only names the
/// input in errors. For in-memory input (tests, fuzzing). No [`TrajectoryLimits`] are applied
/// (see [`check_trajectory_limits`]).
pub fn read_trajectory_from_reader<R: Read>(input: R, path: &Path) -> Result<Trajectory> {
    let mut rdr = csv_reader(input, limits().max_line_bytes);
    let headers = rdr.headers().map_err(|e| csv_error(path, e))?.clone();
    let cols = Columns::new(path, &headers)?;
    let t_col = cols.require("tracking_timestamp_us")?;
    let pos_names = ["tx_world_device", "ty_world_device", "tz_world_device"];
    let quat_names = ["qx_world_device", "qy_world_device", "qz_world_device", "qw_world_device"];
    let mut pos_cols = [0usize; 3];
    for (c, n) in pos_cols.iter_mut().zip(pos_names) {
        *c = cols.require(n)?;
    }
    let mut quat_cols = [0usize; 4];
    for (c, n) in quat_cols.iter_mut().zip(quat_names) {
        *c = cols.require(n)?;
    }
    let quality_col = cols.find("quality_score");
    let gravity_cols = ["gravity_x_world", "gravity_y_world", "gravity_z_world"].map(|n| cols.find(n));
    let has_gravity = gravity_cols.iter().all(Option::is_some);

    let mut traj = Trajectory {
        timestamps_us: Vec::new(),
        T_world_device: Vec::new(),
        quality_score: Vec::new(),
        gravity_world: has_gravity.then(Vec::new),
    };
    let mut rec = csv::StringRecord::new();
    while rdr.read_record(&mut rec).map_err(|e| csv_error(path, e))? {
        let line = rec.position().map_or(0, |p| p.line());
        let t: i64 = field(path, &rec, t_col, "tracking_timestamp_us")?;
        if let Some(&prev) = traj.timestamps_us.last() {
            if t <= prev {
                return Err(Error::data(
                    path,
                    Location::Line(line),
                    ErrorKind::NonMonotonic,
                    format!("tracking_timestamp_us {t} is not after the previous row's {prev}"),
                ));
            }
        }
        let mut p = [0.0f32; 3];
        for k in 0..3 {
            p[k] = finite(path, &rec, field::<f64>(path, &rec, pos_cols[k], pos_names[k])?, pos_names[k])?;
        }
        let mut q = [0.0f32; 4];
        for k in 0..4 {
            q[k] = finite(path, &rec, field::<f64>(path, &rec, quat_cols[k], quat_names[k])?, quat_names[k])?;
        }
        let rotation = crate::rotation::quat_from_xyzw(q).ok_or_else(|| {
            Error::data(
                path,
                Location::Line(line),
                ErrorKind::NotFinite,
                format!("quaternion {q:?} has (near) zero norm"),
            )
        })?;
        traj.timestamps_us.push(t);
        traj.T_world_device.push(Iso3::new(rotation, Vec3::from_array(p)));
        traj.quality_score.push(match quality_col {
            Some(c) => finite(path, &rec, field::<f64>(path, &rec, c, "quality_score")?, "quality_score")?,
            None => 1.0,
        });
        if let Some(g) = traj.gravity_world.as_mut() {
            let mut v = [0.0f32; 3];
            for (k, c) in gravity_cols.iter().enumerate() {
                let c = c.unwrap_or(0);
                v[k] = finite(path, &rec, field::<f64>(path, &rec, c, "gravity")?, "gravity")?;
            }
            g.push(Vec3::from_array(v));
        }
    }
    if traj.is_empty() {
        return Err(Error::data(path, Location::Whole, ErrorKind::Empty, "the trajectory has a header but no rows"));
    }
    Ok(traj)
}

/// The points a reader dropped as outliers (docs/design.md §8): data, not errors. The CLI
/// prints a warning with the counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DroppedPoints {
    /// A position or uncertainty is NaN, infinite, or beyond the range of an `f32`.
    pub not_finite: usize,
    /// Farther from the world origin than [`Limits::max_point_distance_m`].
    pub too_far: usize,
}

impl DroppedPoints {
    /// All dropped points.
    pub fn total(&self) -> usize {
        self.not_finite + self.too_far
    }

    /// A warning for a person (`None` when nothing was dropped).
    pub fn warning(&self, path: &Path) -> Option<String> {
        (self.total() > 0).then(|| {
            format!(
                "warning: {}: dropped {} point(s) as outliers ({} not finite, {} farther than {} m from the origin)",
                path.display(),
                self.total(),
                self.not_finite,
                self.too_far,
                limits().max_point_distance_m
            )
        })
    }
}

/// Reads `semidense_points.csv.gz` / `global_points.csv.gz` (all points, with uncertainties);
/// outliers are dropped silently (see [`read_points_counted`] for their count).
pub fn read_points(path: &Path) -> Result<PointCloud> {
    read_points_counted(path).map(|(pc, _)| pc)
}

/// [`read_points`], with the count of the points dropped as outliers: non-finite values and
/// positions farther than [`Limits::max_point_distance_m`]. A file with more than
/// [`Limits::max_points`] rows, or a line longer than [`Limits::max_line_bytes`], is an error.
pub fn read_points_counted(path: &Path) -> Result<(PointCloud, DroppedPoints)> {
    read_points_with(open_maybe_gz(path)?, path, &limits())
}

/// [`read_points`] from any reader of CSV text (already decompressed); `path` only names the input
/// in errors.
pub fn read_points_from_reader<R: Read>(input: R, path: &Path) -> Result<PointCloud> {
    read_points_with(input, path, &limits()).map(|(pc, _)| pc)
}

/// [`read_points_counted`] from a reader, within the given limits.
pub fn read_points_with<R: Read>(input: R, path: &Path, lim: &Limits) -> Result<(PointCloud, DroppedPoints)> {
    let mut rdr = csv_reader(input, lim.max_line_bytes);
    let headers = rdr.headers().map_err(|e| csv_error(path, e))?.clone();
    let cols = Columns::new(path, &headers)?;
    let names = ["px_world", "py_world", "pz_world", "inv_dist_std", "dist_std"];
    let mut idx = [0usize; 5];
    for (k, n) in names.iter().enumerate() {
        idx[k] = cols.require(n)?;
    }
    let mut pc = PointCloud::default();
    let mut dropped = DroppedPoints::default();
    let mut rows = 0usize;
    let mut rec = csv::StringRecord::new();
    while rdr.read_record(&mut rec).map_err(|e| csv_error(path, e))? {
        rows += 1;
        if rows > lim.max_points {
            let line = rec.position().map_or(0, |p| p.line());
            return Err(crate::io::limits::limit_error(
                path,
                Location::Line(line),
                "the number of points",
                format!("(more than {})", lim.max_points),
                "max_points",
                lim.max_points,
            ));
        }
        let mut v = [0.0f32; 5];
        for k in 0..5 {
            // A number that does not parse is a broken file; one that is not finite (in f32) is
            // an outlier.
            v[k] = field::<f64>(path, &rec, idx[k], names[k])? as f32;
        }
        if !v.iter().all(|x| x.is_finite()) {
            dropped.not_finite += 1;
            continue;
        }
        let p = Vec3::new(v[0], v[1], v[2]);
        if p.length() > lim.max_point_distance_m {
            dropped.too_far += 1;
            continue;
        }
        pc.positions.push(p);
        pc.inv_dist_std.push(v[3]);
        pc.dist_std.push(v[4]);
    }
    // Every row dropped is data (an empty cloud, with the count); no row at all is a broken file.
    if rows == 0 {
        return Err(Error::data(path, Location::Whole, ErrorKind::Empty, "the point file has a header but no points"));
    }
    Ok((pc, dropped))
}

/// The files of one MPS SLAM output folder.
#[derive(Debug, Clone, PartialEq)]
pub struct MpsFiles {
    /// `closed_loop_trajectory.csv`.
    pub trajectory: PathBuf,
    /// `semidense_points.csv.gz` (or `global_points.csv.gz`), if present.
    pub points: Option<PathBuf>,
}

/// Finds the trajectory and points in `dir`, in `dir/slam/` or in `dir/trajectory/`.
pub fn find_mps_files(dir: &Path) -> Option<MpsFiles> {
    for sub in [dir.to_path_buf(), dir.join("slam"), dir.join("trajectory")] {
        let traj = ["closed_loop_trajectory.csv", "closed_loop_trajectory.csv.gz"]
            .iter()
            .map(|n| sub.join(n))
            .find(|p| p.is_file());
        if let Some(trajectory) = traj {
            let points =
                ["semidense_points.csv.gz", "global_points.csv.gz", "semidense_points.csv", "global_points.csv"]
                    .iter()
                    .map(|n| sub.join(n))
                    .find(|p| p.is_file());
            return Some(MpsFiles { trajectory, points });
        }
    }
    None
}

/// Writes a trajectory as `closed_loop_trajectory.csv` with the MPS column set (velocities are
/// finite differences in the device frame, gravity `(0, 0, −9.81)`, `graph_uid` constant, ECEF
/// columns zero). `.gz` paths are gzipped.
pub fn write_trajectory(path: &Path, trajectory: &Trajectory) -> Result<()> {
    let mut w = csv_writer(path)?;
    let header = [
        "graph_uid",
        "tracking_timestamp_us",
        "utc_timestamp_ns",
        "tx_world_device",
        "ty_world_device",
        "tz_world_device",
        "qx_world_device",
        "qy_world_device",
        "qz_world_device",
        "qw_world_device",
        "device_linear_velocity_x_device",
        "device_linear_velocity_y_device",
        "device_linear_velocity_z_device",
        "angular_velocity_x_device",
        "angular_velocity_y_device",
        "angular_velocity_z_device",
        "gravity_x_world",
        "gravity_y_world",
        "gravity_z_world",
        "quality_score",
        "geo_available",
        "tx_ecef_device",
        "ty_ecef_device",
        "tz_ecef_device",
        "qx_ecef_device",
        "qy_ecef_device",
        "qz_ecef_device",
        "qw_ecef_device",
    ];
    let io = |e: csv::Error| Error::io(path, std::io::Error::other(e.to_string()));
    w.write_record(header).map_err(io)?;
    let n = trajectory.len();
    for i in 0..n {
        let pose = &trajectory.T_world_device[i];
        let (a, b) = if i + 1 < n { (i, i + 1) } else { (i.saturating_sub(1), i) };
        let dt = ((trajectory.timestamps_us[b] - trajectory.timestamps_us[a]) as f32 * 1e-6).max(1e-6);
        let (pa, pb) = (&trajectory.T_world_device[a], &trajectory.T_world_device[b]);
        let v_device = pose.rotation.inverse() * ((pb.translation - pa.translation) / dt);
        let w_device = (pa.rotation.inverse() * pb.rotation).to_scaled_axis() / dt;
        let g = trajectory.gravity_world.as_ref().map_or(Vec3::new(0.0, 0.0, -9.81), |g| g[i]);
        let q = pose.rotation;
        let t = pose.translation;
        let rec = [
            "00000000-0000-0000-0000-000000000000".to_string(),
            trajectory.timestamps_us[i].to_string(),
            (trajectory.timestamps_us[i] * 1000).to_string(),
            format!("{:.6}", t.x),
            format!("{:.6}", t.y),
            format!("{:.6}", t.z),
            format!("{:.9}", q.x),
            format!("{:.9}", q.y),
            format!("{:.9}", q.z),
            format!("{:.9}", q.w),
            format!("{:.6}", v_device.x),
            format!("{:.6}", v_device.y),
            format!("{:.6}", v_device.z),
            format!("{:.6}", w_device.x),
            format!("{:.6}", w_device.y),
            format!("{:.6}", w_device.z),
            format!("{:.6}", g.x),
            format!("{:.6}", g.y),
            format!("{:.6}", g.z),
            format!("{}", trajectory.quality_score[i]),
            "0".into(),
            "0".into(),
            "0".into(),
            "0".into(),
            "0".into(),
            "0".into(),
            "0".into(),
            "1".into(),
        ];
        w.write_record(&rec).map_err(io)?;
    }
    w.flush().map_err(|e| Error::io(path, e))
}

/// Writes points as `semidense_points.csv[.gz]` (`uid, graph_uid, px_world, py_world, pz_world,
/// inv_dist_std, dist_std`).
pub fn write_points(path: &Path, points: &PointCloud) -> Result<()> {
    let mut w = csv_writer(path)?;
    let io = |e: csv::Error| Error::io(path, std::io::Error::other(e.to_string()));
    w.write_record(["uid", "graph_uid", "px_world", "py_world", "pz_world", "inv_dist_std", "dist_std"]).map_err(io)?;
    for (i, p) in points.positions.iter().enumerate() {
        w.write_record(&[
            i.to_string(),
            "00000000-0000-0000-0000-000000000000".to_string(),
            format!("{:.6}", p.x),
            format!("{:.6}", p.y),
            format!("{:.6}", p.z),
            format!("{:.6}", points.inv_dist_std[i]),
            format!("{:.6}", points.dist_std[i]),
        ])
        .map_err(io)?;
    }
    w.flush().map_err(|e| Error::io(path, e))
}

fn csv_writer(path: &Path) -> Result<csv::Writer<Box<dyn std::io::Write>>> {
    let f = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let out: Box<dyn std::io::Write> = if path.extension().is_some_and(|e| e == "gz") {
        Box::new(flate2::write::GzEncoder::new(std::io::BufWriter::new(f), flate2::Compression::fast()))
    } else {
        Box::new(std::io::BufWriter::new(f))
    };
    Ok(csv::Writer::from_writer(out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    const HEADER: &str = "graph_uid,tracking_timestamp_us,utc_timestamp_ns,tx_world_device,ty_world_device,tz_world_device,qx_world_device,qy_world_device,qz_world_device,qw_world_device,quality_score\n";

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::File::create(&p).unwrap().write_all(text.as_bytes()).unwrap();
        p
    }

    #[test]
    fn reads_by_column_name_with_extra_columns() {
        let d = tempfile::tempdir().unwrap();
        // Columns shuffled, one unknown column.
        let p = write(d.path(), "t.csv", "qw_world_device,extra,tracking_timestamp_us,tx_world_device,ty_world_device,tz_world_device,qx_world_device,qy_world_device,qz_world_device\n1,9,10,1,2,3,0,0,0\n1,9,20,1,2,4,0,0,0\n");
        let t = read_trajectory(&p).unwrap();
        assert_eq!(t.timestamps_us, vec![10, 20]);
        assert_eq!(t.T_world_device[1].translation, Vec3::new(1.0, 2.0, 4.0));
        assert_eq!(t.quality_score, vec![1.0, 1.0]);
    }

    #[test]
    fn error_classes() {
        let d = tempfile::tempdir().unwrap();
        let row = |t: i64, x: &str| format!("g,{t},0,{x},0,0,0,0,0,1,1\n");
        let cases: Vec<(&str, String, ErrorKind)> = vec![
            ("missing.csv", "tracking_timestamp_us,tx_world_device\n1,2\n".into(), ErrorKind::Missing),
            ("truncated.csv", format!("{HEADER}{}g,20,0,1", row(10, "0")), ErrorKind::Truncated),
            ("nan.csv", format!("{HEADER}{}{}", row(10, "0"), row(20, "nan")), ErrorKind::NotFinite),
            ("backwards.csv", format!("{HEADER}{}{}", row(20, "0"), row(10, "0")), ErrorKind::NonMonotonic),
            ("empty.csv", HEADER.to_string(), ErrorKind::Empty),
            ("syntax.csv", format!("{HEADER}{}", row(10, "abc")), ErrorKind::Syntax),
        ];
        for (name, text, kind) in cases {
            let p = write(d.path(), name, &text);
            let e = read_trajectory(&p).unwrap_err();
            assert_eq!(e.kind(), Some(kind), "{name}: {e}");
            assert!(e.to_string().contains(name), "{e}");
        }
        let e = read_trajectory(&d.path().join("absent.csv")).unwrap_err();
        assert!(matches!(e, Error::Io { .. }));
        // A column named twice is refused; a byte-order mark is not part of the first name.
        let dup_header = HEADER.replace("utc_timestamp_ns", "tx_world_device");
        let p = write(d.path(), "dup_column.csv", &format!("{dup_header}{}", row(10, "0")));
        let e = read_trajectory(&p).unwrap_err();
        assert!(e.to_string().contains("dup_column.csv") && e.to_string().contains("appears twice"), "{e}");
        let p = write(d.path(), "bom.csv", &format!("\u{feff}{HEADER}{}{}", row(10, "0"), row(20, "0")));
        assert_eq!(read_trajectory(&p).unwrap().len(), 2);
        // Timing limits: a 30-day jump, a 1-hour gap, nanosecond timestamps, a gap near i64::MAX.
        let rows = |ts: &[i64]| ts.iter().map(|&t| row(t, "0")).collect::<String>();
        let ms = |n: i64| (0..n).map(|i| i * 1000).collect::<Vec<_>>();
        let mut jump = ms(20);
        jump.push(30 * 86_400_000_000);
        let mut hour = ms(20);
        hour.push(3_600_000_000 + 19_000);
        let ns: Vec<i64> = (0..50).map(|i| i * 1_000_000).collect(); // 1 kHz in ns, read as µs
        let huge = vec![-9_000_000_000_000_000_000, 0, 1000];
        for (name, ts, line) in [
            ("jump.csv", jump, Some(22)),
            ("hour.csv", hour, Some(22)),
            ("ns.csv", ns, None),
            ("huge.csv", huge, Some(3)),
        ] {
            let p = write(d.path(), name, &format!("{HEADER}{}", rows(&ts)));
            let e = read_trajectory(&p).unwrap_err();
            assert_eq!(e.kind(), Some(ErrorKind::Limit), "{name}: {e}");
            let msg = e.to_string();
            assert!(msg.contains(name), "{msg}");
            if let Some(l) = line {
                assert!(msg.contains(&format!("line {l}:")), "{name}: {msg}");
            }
            // Raising the limits lets the same file through.
            let all = TrajectoryLimits { max_gap_s: f64::MAX, max_span_s: f64::MAX, min_median_rate_hz: 0.0 };
            read_trajectory_with_limits(&p, &all).unwrap();
        }
        // Line numbers point at the bad row.
        let p = write(d.path(), "line.csv", &format!("{HEADER}{}{}{}", row(10, "0"), row(20, "0"), row(30, "inf")));
        assert!(read_trajectory(&p).unwrap_err().to_string().contains("line 4"));
    }

    #[test]
    fn write_then_read_round_trip() {
        let d = tempfile::tempdir().unwrap();
        let traj = Trajectory {
            timestamps_us: vec![0, 16_667, 33_333],
            T_world_device: (0..3)
                .map(|i| Iso3::new(glam::Quat::from_rotation_z(0.1 * i as f32), Vec3::new(i as f32, 0.5, -0.25)))
                .collect(),
            quality_score: vec![1.0; 3],
            gravity_world: None,
        };
        let p = d.path().join("closed_loop_trajectory.csv");
        write_trajectory(&p, &traj).unwrap();
        let back = read_trajectory(&p).unwrap();
        assert_eq!(back.timestamps_us, traj.timestamps_us);
        for (a, b) in back.T_world_device.iter().zip(&traj.T_world_device) {
            assert!((a.translation - b.translation).length() < 1e-5);
            assert!(a.rotation.dot(b.rotation).abs() > 1.0 - 1e-7);
        }
        let pc =
            PointCloud { positions: vec![Vec3::new(1.0, 2.0, 3.0)], inv_dist_std: vec![0.0005], dist_std: vec![0.01] };
        let p = d.path().join("semidense_points.csv.gz");
        write_points(&p, &pc).unwrap();
        assert_eq!(read_points(&p).unwrap(), pc);
    }

    #[test]
    fn empty_point_file_and_filter() {
        let d = tempfile::tempdir().unwrap();
        let hdr = "uid,graph_uid,px_world,py_world,pz_world,inv_dist_std,dist_std\n";
        let p = write(d.path(), "semidense_points.csv", hdr);
        assert_eq!(read_points(&p).unwrap_err().kind(), Some(ErrorKind::Empty));
        let p = write(
            d.path(),
            "p.csv",
            &format!("{hdr}1,g,1,2,3,0.0005,0.01\n2,g,4,5,6,0.002,0.01\n3,g,7,8,9,0.0005,0.06\n"),
        );
        let pc = read_points(&p).unwrap();
        assert_eq!(pc.len(), 3);
        assert_eq!(pc.filtered(ConfidenceFilter::default()), vec![Vec3::new(1.0, 2.0, 3.0)]);
        assert_eq!(pc.filtered(ConfidenceFilter::NONE).len(), 3);
    }
}
