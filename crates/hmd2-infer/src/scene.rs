//! The live scene of the streaming tracker: SLAM points that arrive over time.
//!
//! A live session has no full point cloud at the start. Points are added as they come
//! ([`crate::Tracker::add_points`]), deduplicated on a grid (default 1 cm: at most 0.87 cm of distance
//! error in grids whose values span 0–10 cm), and capped in number (the points farthest from the
//! head are evicted first), so memory stays bounded over hours. The voxel index
//! ([`hmd2_voxel::SceneIndex`]) is rebuilt from the points within `index_radius_m` of the head
//! (horizontally) when new points are waiting and at least `rebuild_every_frames` frames have
//! passed, or when the head has moved more than half the radius from where the index was built;
//! a frame's cube reaches at most √2 m from the head, so the index always covers it. Rebuilds use
//! a fixed scene origin (the first point, rounded to metres) so results do not depend on when
//! they happened.

use std::collections::HashSet;

use glam::Vec3;

use hmd2_core::Iso3;
use hmd2_voxel::{SceneIndex, VoxelGrid};

use crate::error::Result;

/// How the tracker keeps and indexes scene points (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneConfig {
    /// Dedup grid (m); `None` keeps every point.
    pub dedup_cell_m: Option<f32>,
    /// At most this many points are kept.
    pub max_points: usize,
    /// Points within this horizontal distance of the head go into the index (m, ≥ 3).
    pub index_radius_m: f32,
    /// New points are indexed at most this often (frames).
    pub rebuild_every_frames: u32,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self { dedup_cell_m: Some(0.01), max_points: 2_000_000, index_radius_m: 8.0, rebuild_every_frames: 30 }
    }
}

/// Points that grow over time, and the index built from them (the tracker's; see the module docs).
#[derive(Debug)]
pub(crate) struct LiveScene {
    config: SceneConfig,
    points: Vec<Vec3>,
    cells: HashSet<[i32; 3]>,
    origin: Option<Vec3>,
    index: Option<SceneIndex>,
    index_centre: Vec3,
    pending: usize,
    frames_since_rebuild: u32,
    rebuilds: u64,
    scratch: Vec<Vec3>,
}

impl LiveScene {
    pub fn new(config: SceneConfig) -> Self {
        Self {
            config,
            points: Vec::new(),
            cells: HashSet::new(),
            origin: None,
            index: None,
            index_centre: Vec3::ZERO,
            pending: 0,
            frames_since_rebuild: 0,
            rebuilds: 0,
            scratch: Vec::new(),
        }
    }

    /// Adds world points (m); non-finite ones are skipped. Returns how many were new.
    pub fn add_points(&mut self, points: &[Vec3], head: Option<Vec3>) -> usize {
        let mut added = 0;
        for &p in points {
            if !p.is_finite() || p.abs().max_element() > 1.0e5 {
                continue;
            }
            if let Some(c) = self.config.dedup_cell_m {
                let key = [(p.x / c).floor() as i32, (p.y / c).floor() as i32, (p.z / c).floor() as i32];
                if !self.cells.insert(key) {
                    continue;
                }
            }
            if self.origin.is_none() {
                self.origin = Some(p.round());
            }
            self.points.push(p);
            added += 1;
        }
        self.pending += added;
        if self.points.len() > self.config.max_points {
            self.evict(head.unwrap_or(self.index_centre));
        }
        added
    }

    fn evict(&mut self, head: Vec3) {
        let keep = self.config.max_points * 9 / 10;
        let d2 = |p: &Vec3| ((p.x - head.x).powi(2) + (p.y - head.y).powi(2)) as f64;
        self.points.select_nth_unstable_by(keep, |a, b| d2(a).total_cmp(&d2(b)));
        self.points.truncate(keep);
        if let Some(c) = self.config.dedup_cell_m {
            self.cells.clear();
            for p in &self.points {
                self.cells.insert([(p.x / c).floor() as i32, (p.y / c).floor() as i32, (p.z / c).floor() as i32]);
            }
        }
        self.pending += 1;
    }

    /// Forgets every point.
    pub fn clear(&mut self) {
        self.points.clear();
        self.cells.clear();
        self.origin = None;
        self.index = None;
        self.pending = 0;
    }

    /// The points held (m, world).
    pub fn points(&self) -> &[Vec3] {
        &self.points
    }

    /// Points held.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Index rebuilds so far.
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    /// Rebuilds the index if needed for a head at `head` (see the module docs).
    pub fn update(&mut self, head: Vec3) -> Result<()> {
        self.frames_since_rebuild = self.frames_since_rebuild.saturating_add(1);
        let r = self.config.index_radius_m.max(3.0);
        let moved = {
            let d = head - self.index_centre;
            (d.x * d.x + d.y * d.y).sqrt() > 0.5 * r
        };
        let due =
            self.pending > 0 && (self.index.is_none() || self.frames_since_rebuild >= self.config.rebuild_every_frames);
        if !(due || (moved && !self.points.is_empty())) {
            return Ok(());
        }
        let r2 = r * r;
        self.scratch.clear();
        self.scratch
            .extend(self.points.iter().copied().filter(|p| (p.x - head.x).powi(2) + (p.y - head.y).powi(2) <= r2));
        self.index = match (self.scratch.is_empty(), self.origin) {
            (false, Some(o)) => Some(SceneIndex::with_origin(&self.scratch, o)?),
            _ => None,
        };
        self.index_centre = head;
        self.pending = 0;
        self.frames_since_rebuild = 0;
        self.rebuilds += 1;
        Ok(())
    }

    /// The grid of one frame; `false` (and `out` untouched) when no points are indexed yet.
    #[allow(non_snake_case)]
    pub fn voxelize(&self, T_world_head: &Iso3, out: &mut VoxelGrid) -> Result<bool> {
        match &self.index {
            Some(ix) => {
                ix.voxelize_frame_into(T_world_head, out)?;
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// Points held and the capacity of the dedup set (memory checks).
    pub fn footprint(&self) -> (usize, usize) {
        (self.points.len(), self.cells.len())
    }
}
