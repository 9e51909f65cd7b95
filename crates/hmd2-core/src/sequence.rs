//! A recording as the engine sees it: the measured head trajectory, the scene points and,
//! when present, the ground-truth body. [`Sequence::load`] reads every layout hmd2 accepts:
//!
//! - a **Nymeria** sequence: `<seq>/recording_head/mps/slam/closed_loop_trajectory.csv` (+ points)
//!   and `<seq>/body/xdata.npz`;
//! - a **bare Aria MPS** folder: the trajectory in the folder itself, in `slam/` or in `trajectory/`;
//! - a folder written by **`hmd2 dataset`**: the Nymeria layout with `body/body.bvh` instead of
//!   `xdata.npz` (the BVH is in the same world frame as the trajectory).

use std::path::{Path, PathBuf};

use crate::error::{Error, ErrorKind, Location, Result};
use crate::io::aria::{self, PointCloud, Trajectory};
use crate::motion::Motion;
use crate::transform::Iso3;

/// Where each part of a sequence was found.
#[derive(Debug, Clone, PartialEq)]
pub struct SequencePaths {
    /// The sequence folder.
    pub root: PathBuf,
    /// `closed_loop_trajectory.csv`.
    pub trajectory: PathBuf,
    /// The SLAM point file, when there is one.
    pub points: Option<PathBuf>,
    /// The ground-truth body file (`body/`), when there is one.
    pub body: Option<PathBuf>,
}

/// A loaded recording.
#[derive(Debug, Clone)]
#[allow(non_snake_case)]
pub struct Sequence {
    /// The folder's name.
    pub name: String,
    /// Where each part was found.
    pub paths: SequencePaths,
    /// The device trajectory (`T_world_device`, ~1 kHz).
    pub trajectory: Trajectory,
    /// Raw points (apply a [`aria::ConfidenceFilter`] before use); outliers already dropped.
    pub points: Option<PointCloud>,
    /// The points dropped from [`Sequence::points`] as outliers (non-finite, absurdly far;
    /// docs/design.md §8). Print [`aria::DroppedPoints::warning`].
    pub points_dropped: aria::DroppedPoints,
    /// Ground-truth body in the trajectory's world frame, when the sequence has one.
    pub body: Option<Motion>,
    /// The device→head calibration in use.
    pub T_device_head: Iso3,
}

impl Sequence {
    /// Finds the parts of a sequence folder without reading them.
    pub fn locate(root: &Path) -> Result<SequencePaths> {
        let nymeria_mps = root.join("recording_head").join("mps");
        let mps = aria::find_mps_files(&nymeria_mps).or_else(|| aria::find_mps_files(root)).ok_or_else(|| {
            Error::data(
                root,
                Location::Whole,
                ErrorKind::Missing,
                "no closed_loop_trajectory.csv in the folder, slam/, trajectory/ or recording_head/mps/slam/",
            )
        })?;
        let body = ["body/xdata.npz", "body/body.bvh"].iter().map(|p| root.join(p)).find(|p| p.is_file());
        Ok(SequencePaths { root: root.to_path_buf(), trajectory: mps.trajectory, points: mps.points, body })
    }

    /// Loads a sequence with the default calibration ([`crate::calibration::default_T_device_head`])
    /// and the [`aria::TrajectoryLimits`] in force ([`crate::io::limits::limits`]).
    pub fn load(root: &Path) -> Result<Self> {
        Self::load_with_limits(root, &crate::io::limits::limits().trajectory)
    }

    /// [`Sequence::load`] with other trajectory limits.
    pub fn load_with_limits(root: &Path, limits: &aria::TrajectoryLimits) -> Result<Self> {
        let paths = Self::locate(root)?;
        let trajectory = aria::read_trajectory_with_limits(&paths.trajectory, limits)?;
        let (points, points_dropped) = match paths.points.as_deref().map(aria::read_points_counted).transpose()? {
            Some((pc, dropped)) => (Some(pc), dropped),
            None => (None, aria::DroppedPoints::default()),
        };
        let body = match paths.body.as_deref() {
            Some(p) => Some(crate::io::read_body(p)?),
            None => None,
        };
        let name = root.file_name().map_or_else(|| root.display().to_string(), |n| n.to_string_lossy().into_owned());
        Ok(Self {
            name,
            paths,
            trajectory,
            points,
            points_dropped,
            body,
            T_device_head: crate::calibration::default_T_device_head(),
        })
    }

    /// `T_world_head` per trajectory sample.
    #[allow(non_snake_case)]
    pub fn T_world_head(&self) -> Vec<Iso3> {
        self.trajectory.T_world_device.iter().map(|t| *t * self.T_device_head).collect()
    }

    /// `T_world_head` resampled to `fps`: (times in s from the first sample, poses).
    #[allow(non_snake_case)]
    pub fn T_world_head_at(&self, fps: f64) -> Result<(Vec<f64>, Vec<Iso3>)> {
        crate::resample::resample_poses(&self.trajectory.times_s(), &self.T_world_head(), fps)
    }
}
