//! The scene index: a uniform hash grid of 0.1 m cells, built once per scene.
//!
//! Points are stored relative to the scene origin (f32), sorted by column — the cell's `(ix, iy)`
//! with `ix = ⌊x / 0.1⌋` computed as `⌊x · 10⌋` — and by z inside a column, so the cells of a
//! column between two heights are one contiguous run found by binary search. An open-addressing
//! hash table (linear probing, load ≤ ½, the same hash on CPU and GPU) maps a column to its run.
//! A frame therefore touches only the columns its cube (CPU) or a voxel's 0.1 m ball (GPU) reaches:
//! the cost of a frame depends on the points near the head, not on the size of the scene.

use glam::Vec3;
use rayon::prelude::*;

use crate::cube::{FrameCube, RelCube};
use crate::error::VoxelError;

/// `1 / CELL_SIZE_M`: cell index of a coordinate is `⌊x · INV_CELL⌋`.
pub(crate) const INV_CELL: f32 = 10.0;
/// Scene-frame coordinates must stay within this (m) so that f32 cell indices are exact enough.
pub const MAX_SCENE_RADIUS_M: f32 = 100_000.0;
/// Linear probing gives up after this many slots; the table grows until every key is closer.
pub(crate) const MAX_PROBE_LIMIT: u32 = 256;
/// Empty hash slot marker: a slot is empty when its `count` is 0.
pub(crate) const EMPTY: [u32; 4] = [0, 0, 0, 0];

/// The hash of a column `(ix, iy)`; the WGSL shader implements the same function.
#[inline(always)]
pub(crate) fn column_hash(ix: i32, iy: i32) -> u32 {
    let mut h = (ix as u32).wrapping_mul(0x8da6_b343) ^ (iy as u32).wrapping_mul(0xd816_3841);
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846c_a68b);
    h ^= h >> 16;
    h
}

/// Cell index of a scene-frame coordinate.
#[inline(always)]
pub(crate) fn cell_of(x: f32) -> i32 {
    (x * INV_CELL).floor() as i32
}

/// One non-empty column in sorted order (the CPU walks these sequentially along a row).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Column {
    pub start: u32,
    pub count: u32,
    /// Lowest and highest z of its points (m, scene frame).
    pub z_min: f32,
    pub z_max: f32,
}

/// A scene's points, indexed for per-frame voxelization. Build once per scene.
#[derive(Debug, Clone)]
pub struct SceneIndex {
    origin: Vec3,
    /// Scene-frame points `[x, y, z, 0]`, sorted by column then z (GPU layout).
    pub(crate) points: Vec<[f32; 4]>,
    /// The same points as separate coordinate arrays (the CPU path's vector loads).
    pub(crate) xs: Vec<f32>,
    pub(crate) ys: Vec<f32>,
    pub(crate) zs: Vec<f32>,
    /// Hash slots `[ix as u32, iy as u32, start, count]`; `count == 0` marks an empty slot.
    pub(crate) table: Vec<[u32; 4]>,
    /// For each slot, the ordinal of its column in [`Self::columns`] (CPU only).
    pub(crate) slot_column: Vec<u32>,
    /// The non-empty columns in the order of `points` (by ix, then iy).
    pub(crate) columns: Vec<Column>,
    pub(crate) mask: u32,
    /// The longest probe sequence any stored column needs (1 = found in its home slot).
    pub(crate) max_probe: u32,
    n_columns: usize,
    max_column_len: usize,
}

impl SceneIndex {
    /// Indexes world points (e.g. `PointCloud::filtered(ConfidenceFilter::default())`). The scene
    /// origin is the integer-metre point nearest to the centre of their bounding box.
    ///
    /// ```
    /// use hmd2_voxel::glam::Vec3;
    /// use hmd2_voxel::{SceneIndex, VoxelError};
    ///
    /// let index = SceneIndex::new(&[Vec3::new(10.2, -3.0, 1.0), Vec3::new(12.9, -1.0, 2.6)])?;
    /// assert_eq!((index.len(), index.column_count()), (2, 2));
    /// assert_eq!(index.origin(), Vec3::new(12.0, -2.0, 2.0)); // whole metres near the middle
    /// // Bad input is an error naming the point, not a panic.
    /// let bad = SceneIndex::new(&[Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0)]);
    /// assert!(matches!(bad, Err(VoxelError::BadPoint { index: 1, .. })));
    /// # Ok::<(), VoxelError>(())
    /// ```
    pub fn new(points_world: &[Vec3]) -> Result<Self, VoxelError> {
        let origin = auto_origin(points_world)?;
        Self::with_origin(points_world, origin)
    }

    /// Indexes world points relative to a given origin (m). Pinning the origin makes results
    /// bit-reproducible across scenes that differ by some points (the origin decides the f32
    /// rounding of scene-frame coordinates).
    pub fn with_origin(points_world: &[Vec3], origin: Vec3) -> Result<Self, VoxelError> {
        if !origin.is_finite() {
            return Err(VoxelError::InvalidInput(format!("scene origin {origin} is not finite")));
        }
        if points_world.len() >= u32::MAX as usize / 2 {
            return Err(VoxelError::InvalidInput(format!("{} points is too many", points_world.len())));
        }
        let mut keyed: Vec<(i32, i32, [f32; 4])> = Vec::with_capacity(points_world.len());
        for (index, p) in points_world.iter().enumerate() {
            if !p.is_finite() {
                return Err(VoxelError::BadPoint { index, value: p.to_array(), detail: "not finite" });
            }
            let r = *p - origin;
            if r.abs().max_element() > MAX_SCENE_RADIUS_M {
                return Err(VoxelError::BadPoint {
                    index,
                    value: p.to_array(),
                    detail: "farther than 100 km from the scene origin",
                });
            }
            keyed.push((cell_of(r.x), cell_of(r.y), [r.x, r.y, r.z, 0.0]));
        }
        keyed.par_sort_unstable_by(|a, b| (a.0, a.1).cmp(&(b.0, b.1)).then(a.2[2].total_cmp(&b.2[2])));

        // Runs of equal columns.
        let mut runs: Vec<(i32, i32, u32, u32)> = Vec::new();
        for (n, (ix, iy, _)) in keyed.iter().enumerate() {
            match runs.last_mut() {
                Some(last) if last.0 == *ix && last.1 == *iy => last.3 += 1,
                _ => runs.push((*ix, *iy, n as u32, 1)),
            }
        }
        let points: Vec<[f32; 4]> = keyed.into_iter().map(|k| k.2).collect();
        let max_column_len = runs.iter().map(|r| r.3 as usize).max().unwrap_or(0);
        let columns: Vec<Column> = runs
            .iter()
            .map(|&(_, _, start, count)| Column {
                start,
                count,
                z_min: points[start as usize][2],
                z_max: points[(start + count - 1) as usize][2],
            })
            .collect();

        let mut size = (2 * runs.len()).next_power_of_two().max(16);
        loop {
            if let Some((table, slot_column, max_probe)) = build_table(&runs, size) {
                return Ok(Self {
                    origin,
                    xs: points.iter().map(|p| p[0]).collect(),
                    ys: points.iter().map(|p| p[1]).collect(),
                    zs: points.iter().map(|p| p[2]).collect(),
                    points,
                    slot_column,
                    columns,
                    mask: (size - 1) as u32,
                    table,
                    max_probe,
                    n_columns: runs.len(),
                    max_column_len,
                });
            }
            size *= 2;
        }
    }

    /// The scene origin (world, m): scene-frame coordinates are `p_world − origin`.
    pub fn origin(&self) -> Vec3 {
        self.origin
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the scene has no point (every voxel is then 0.1).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Number of non-empty 0.1 m columns.
    pub fn column_count(&self) -> usize {
        self.n_columns
    }

    /// Most points in one column.
    pub fn max_column_len(&self) -> usize {
        self.max_column_len
    }

    /// The indexed points back in the world frame (in index order).
    pub fn points_world(&self) -> impl Iterator<Item = Vec3> + '_ {
        self.points.iter().map(|p| Vec3::new(p[0], p[1], p[2]) + self.origin)
    }

    /// The ordinal (in [`Self::columns`]) of column `(ix, iy)`, if non-empty.
    #[inline(always)]
    pub(crate) fn column_ordinal(&self, ix: i32, iy: i32) -> Option<usize> {
        let key = [ix as u32, iy as u32];
        let mut slot = column_hash(ix, iy) & self.mask;
        for _ in 0..self.max_probe {
            let s = self.table[slot as usize];
            if s[3] == 0 {
                return None;
            }
            if s[0] == key[0] && s[1] == key[1] {
                return Some(self.slot_column[slot as usize] as usize);
            }
            slot = (slot + 1) & self.mask;
        }
        None
    }

    /// The `(start, count)` run of column `(ix, iy)` in [`Self::points`], if non-empty.
    #[cfg(test)]
    pub(crate) fn column(&self, ix: i32, iy: i32) -> Option<(usize, usize)> {
        self.column_ordinal(ix, iy).map(|o| (self.columns[o].start as usize, self.columns[o].count as usize))
    }

    pub(crate) fn rel_cube(&self, T_world_head: &hmd2_core::Iso3, frame: usize) -> Result<RelCube, VoxelError> {
        if !T_world_head.is_finite() {
            return Err(VoxelError::NonFinitePose { frame });
        }
        Ok(FrameCube::from_T_world_head(T_world_head).relative_to(self.origin))
    }

    pub(crate) fn rel_cubes(&self, T_world_head: &[hmd2_core::Iso3]) -> Result<Vec<RelCube>, VoxelError> {
        T_world_head.iter().enumerate().map(|(f, t)| self.rel_cube(t, f)).collect()
    }
}

fn auto_origin(points_world: &[Vec3]) -> Result<Vec3, VoxelError> {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for (index, p) in points_world.iter().enumerate() {
        if !p.is_finite() {
            return Err(VoxelError::BadPoint { index, value: p.to_array(), detail: "not finite" });
        }
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    if points_world.is_empty() {
        return Ok(Vec3::ZERO);
    }
    // Midpoint in f64 (no overflow), rounded to whole metres: exact and easy to reason about.
    let mid = (lo.as_dvec3() + hi.as_dvec3()) * 0.5;
    Ok(mid.round().as_vec3())
}

/// Linear-probing table of `size` slots (a power of two) and each slot's column ordinal; `None`
/// if a key would probe too far.
#[allow(clippy::type_complexity)]
fn build_table(runs: &[(i32, i32, u32, u32)], size: usize) -> Option<(Vec<[u32; 4]>, Vec<u32>, u32)> {
    let mask = (size - 1) as u32;
    let mut table = vec![EMPTY; size];
    let mut slot_column = vec![u32::MAX; size];
    let mut max_probe = 1;
    for (ordinal, &(ix, iy, start, count)) in runs.iter().enumerate() {
        let mut slot = column_hash(ix, iy) & mask;
        let mut probe = 1;
        while table[slot as usize][3] != 0 {
            slot = (slot + 1) & mask;
            probe += 1;
            if probe > MAX_PROBE_LIMIT {
                return None;
            }
        }
        table[slot as usize] = [ix as u32, iy as u32, start, count];
        slot_column[slot as usize] = ordinal as u32;
        max_probe = max_probe.max(probe);
    }
    Some((table, slot_column, max_probe))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_point_is_found_in_its_column() {
        let pts: Vec<Vec3> = (0..2000)
            .map(|n| {
                let t = n as f32;
                Vec3::new((t * 0.37).sin() * 3.0, (t * 0.11).cos() * 2.0, (t * 0.05).sin())
            })
            .collect();
        let idx = SceneIndex::new(&pts).unwrap();
        assert_eq!(idx.len(), pts.len());
        let mut seen = 0;
        for p in &idx.points {
            let (s, c) = idx.column(cell_of(p[0]), cell_of(p[1])).expect("column present");
            let run = &idx.points[s..s + c];
            assert!(run.windows(2).all(|w| w[0][2] <= w[1][2]), "z-sorted");
            assert!(run.iter().any(|q| q == p));
            seen += 1;
        }
        assert_eq!(seen, 2000);
        assert!(idx.column(100_000, -5).is_none());
        assert!(idx.max_probe >= 1 && idx.max_probe <= MAX_PROBE_LIMIT);
    }

    #[test]
    fn rejects_bad_points_with_their_index() {
        let pts = [Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0)];
        match SceneIndex::new(&pts) {
            Err(VoxelError::BadPoint { index: 1, .. }) => {}
            other => panic!("{other:?}"),
        }
        let far = [Vec3::ZERO, Vec3::new(3.0e5, 0.0, 0.0)];
        assert!(matches!(SceneIndex::with_origin(&far, Vec3::ZERO), Err(VoxelError::BadPoint { index: 1, .. })));
    }

    #[test]
    fn origin_is_whole_metres_near_the_bbox_centre() {
        let idx = SceneIndex::new(&[Vec3::new(10.2, -3.0, 1.0), Vec3::new(12.9, -1.0, 2.6)]).unwrap();
        assert_eq!(idx.origin(), Vec3::new(12.0, -2.0, 2.0));
        assert_eq!(SceneIndex::new(&[]).unwrap().origin(), Vec3::ZERO);
    }
}
