//! CPU paths: the hash-grid path and the brute-force oracle, and the [`SceneIndex`] methods
//! that run them. Both evaluate the recipe of [`crate::cube`] with the same f32 operations.
//!
//! The index (`index.rs`) is the data structure; this file is what reads it, so the imports point
//! one way: cpu → index.

use rayon::prelude::*;

use crate::cube::{dist2_to_voxel, finish, yaw_coords, RelCube};
use crate::error::VoxelError;
use crate::index::{cell_of, SceneIndex, INV_CELL};
use crate::{voxel_index, VoxelGrid, CUBE_HALF_EXTENT_M, GRID_DIM, VOXELS_PER_FRAME};

/// The CPU entry points (hash-grid path and brute force).
impl SceneIndex {
    /// One frame's grid on the CPU (hash-grid path), written to `out`.
    pub fn voxelize_frame_into(&self, T_world_head: &hmd2_core::Iso3, out: &mut VoxelGrid) -> Result<(), VoxelError> {
        let cube = self.rel_cube(T_world_head, 0)?;
        grid_frame(self, &cube, out);
        Ok(())
    }

    /// One frame's grid on the CPU (hash-grid path).
    pub fn voxelize_frame(&self, T_world_head: &hmd2_core::Iso3) -> Result<Box<VoxelGrid>, VoxelError> {
        let mut out = Box::new([0.0; VOXELS_PER_FRAME]);
        self.voxelize_frame_into(T_world_head, &mut out)?;
        Ok(out)
    }

    /// One frame's grid by brute force: the definition, literally (every point × every voxel, no
    /// index). The oracle of the tests; slow.
    pub fn voxelize_frame_brute(&self, T_world_head: &hmd2_core::Iso3) -> Result<Box<VoxelGrid>, VoxelError> {
        let cube = self.rel_cube(T_world_head, 0)?;
        let mut out = Box::new([0.0; VOXELS_PER_FRAME]);
        brute_frame(&self.points, &cube, &mut out);
        Ok(out)
    }

    /// Grids of many frames on the CPU, parallel over frames (rayon's pool): `[frames, 10, 10, 10]`
    /// flattened, k fastest.
    pub fn voxelize_batch(&self, T_world_head: &[hmd2_core::Iso3]) -> Result<Vec<f32>, VoxelError> {
        let mut out = vec![0.0; T_world_head.len() * VOXELS_PER_FRAME];
        self.voxelize_batch_into(T_world_head, &mut out, |_| {})?;
        Ok(out)
    }

    /// [`Self::voxelize_batch`] into a caller's buffer (`frames × 1000`), calling `progress(frames
    /// done)` every few thousand frames.
    ///
    /// ```
    /// use hmd2_core::Iso3;
    /// use hmd2_voxel::glam::Vec3;
    /// use hmd2_voxel::{synthetic, SceneIndex, VoxelError, VOXELS_PER_FRAME};
    ///
    /// let points = synthetic::building(5_000, 7);
    /// let poses = synthetic::walk(synthetic::building_side_m(points.len()), 120, 7); // 2 s at 60 Hz
    /// let index = SceneIndex::new(&points)?;
    /// let mut out = vec![0.0; poses.len() * VOXELS_PER_FRAME];
    /// let mut reported = 0;
    /// index.voxelize_batch_into(&poses, &mut out, |done| reported = done)?;
    /// assert_eq!(reported, poses.len());
    /// // The same numbers as the brute-force definition.
    /// let brute = index.voxelize_batch_brute(&poses)?;
    /// assert!(out.iter().zip(&brute).all(|(a, b)| (a - b).abs() <= 1e-6));
    /// // A buffer of the wrong size is an error, and so is a non-finite pose.
    /// assert!(matches!(index.voxelize_batch_into(&poses, &mut out[1..], |_| {}), Err(VoxelError::Shape(_))));
    /// let nan = Iso3::from_translation(Vec3::NAN);
    /// assert!(matches!(index.voxelize_batch(&[poses[0], nan]), Err(VoxelError::NonFinitePose { frame: 1 })));
    /// # Ok::<(), VoxelError>(())
    /// ```
    pub fn voxelize_batch_into(
        &self,
        T_world_head: &[hmd2_core::Iso3],
        out: &mut [f32],
        mut progress: impl FnMut(usize),
    ) -> Result<(), VoxelError> {
        crate::check_batch_output(T_world_head.len(), out.len())?;
        let cubes = self.rel_cubes(T_world_head)?;
        const BLOCK: usize = 4096;
        let mut done = 0;
        for (cubes, out) in cubes.chunks(BLOCK).zip(out.chunks_mut(BLOCK * VOXELS_PER_FRAME)) {
            out.par_chunks_mut(VOXELS_PER_FRAME).zip(cubes.par_iter()).with_min_len(16).for_each(|(grid, cube)| {
                let grid: &mut VoxelGrid = grid.try_into().expect("chunks of VOXELS_PER_FRAME");
                grid_frame(self, cube, grid);
            });
            done += cubes.len();
            progress(done);
        }
        Ok(())
    }

    /// Grids of many frames by brute force (the definition; slow), parallel over frames.
    pub fn voxelize_batch_brute(&self, T_world_head: &[hmd2_core::Iso3]) -> Result<Vec<f32>, VoxelError> {
        let cubes = self.rel_cubes(T_world_head)?;
        let mut out = vec![0.0; T_world_head.len() * VOXELS_PER_FRAME];
        out.par_chunks_mut(VOXELS_PER_FRAME).zip(cubes.par_iter()).for_each(|(grid, cube)| {
            let grid: &mut VoxelGrid = grid.try_into().expect("chunks of VOXELS_PER_FRAME");
            brute_frame(&self.points, cube, grid);
        });
        Ok(out)
    }
}

/// Slack (m) added to every cell range so f32 rounding can never drop a cell that holds a point.
const MARGIN_M: f32 = 0.002;

/// The hash-grid path for one frame.
///
/// Each point inside the cube updates only the voxel whose 0.2 m cell holds it: voxel centres are
/// 0.2 m apart, so along every axis a point is ≥ 0.1 m from every other voxel's centre — at or
/// beyond the truncation. The columns scanned are those the rotated cube's footprint touches: per
/// row of columns (fixed ix) the non-empty ones are consecutive in memory, found by two hash
/// lookups, and scanned as one run, except that long columns crossing the cube's top or bottom
/// are cut to the cube's height by binary search.
pub(crate) fn grid_frame(index: &SceneIndex, cube: &RelCube, out: &mut VoxelGrid) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports the features the function enables.
            unsafe { grid_frame_avx2(index, cube, out) };
            return;
        }
    }
    grid_frame_impl(index, cube, out)
}

/// The same code compiled for AVX2 + FMA (otherwise `mul_add` is a libm call and the point loop
/// is scalar).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn grid_frame_avx2(index: &SceneIndex, cube: &RelCube, out: &mut VoxelGrid) {
    grid_frame_impl(index, cube, out)
}

/// Columns longer than this that cross the cube's top or bottom are cut by binary search;
/// shorter ones are scanned whole (the inclusion test rejects the extra points).
const CUT_COLUMNS_LONGER_THAN: u32 = 16;

#[inline(always)]
fn grid_frame_impl(index: &SceneIndex, cube: &RelCube, out: &mut VoxelGrid) {
    // One extra slot: points outside the cube write there (keeps the scatter branch-free).
    let mut best = [f32::INFINITY; VOXELS_PER_FRAME + 1];
    if !index.is_empty() {
        let [cx, cy, cz] = cube.centre;
        let (c, s) = (cube.cos, cube.sin);
        let h = CUBE_HALF_EXTENT_M;
        // Footprint corners, in order around the square: c ± h·x̂ ± h·ŷ, x̂ = (c, s), ŷ = (−s, c).
        let corners = [(h, h), (-h, h), (-h, -h), (h, -h)].map(|(a, b)| (cx + a * c - b * s, cy + a * s + b * c));
        let half_x = h * (c.abs() + s.abs());
        let zlo = cz - h - MARGIN_M;
        let zhi = cz + h + MARGIN_M;
        for ix in cell_of(cx - half_x - MARGIN_M)..=cell_of(cx + half_x + MARGIN_M) {
            let x0 = ix as f32 / INV_CELL - MARGIN_M;
            let x1 = (ix as f32 + 1.0) / INV_CELL + MARGIN_M;
            let Some((ylo, yhi)) = band_y_range(&corners, x0, x1) else { continue };
            let (iy0, iy1) = (cell_of(ylo - MARGIN_M), cell_of(yhi + MARGIN_M));
            let Some((first, iy_first)) = (iy0..=iy1).find_map(|iy| index.column_ordinal(ix, iy).map(|o| (o, iy)))
            else {
                continue;
            };
            let last = (iy_first..=iy1).rev().find_map(|iy| index.column_ordinal(ix, iy)).unwrap_or(first);
            // Merge consecutive columns into runs of points; cut the long ones that cross z.
            let mut run = (0usize, 0usize);
            for col in &index.columns[first..=last] {
                let (a, b) = (col.start as usize, (col.start + col.count) as usize);
                let whole = col.count <= CUT_COLUMNS_LONGER_THAN || (col.z_min >= zlo && col.z_max <= zhi);
                if whole && col.z_max >= zlo && col.z_min <= zhi {
                    if run.1 == a {
                        run.1 = b;
                    } else {
                        scan(index, run, cube, &mut best);
                        run = (a, b);
                    }
                } else if !whole && col.z_max >= zlo && col.z_min <= zhi {
                    let zs = &index.zs[a..b];
                    let lo = a + zs.partition_point(|&z| z < zlo);
                    let hi = a + zs.partition_point(|&z| z <= zhi);
                    scan(index, (lo, hi), cube, &mut best);
                }
            }
            scan(index, run, cube, &mut best);
        }
    }
    for (o, b) in out.iter_mut().zip(best.iter()) {
        *o = finish(*b);
    }
}

/// Points `range` of the index: each inside point lowers its voxel's squared distance.
///
/// Vectorisable first half (yaw-frame coordinates, voxel, squared distance — the recipe of
/// [`crate::cube`]: the offsets `(2n − 9)/10` are exactly [`crate::VOXEL_OFFSETS_M`]), then a
/// scalar scatter of the minima.
#[inline(always)]
fn scan(index: &SceneIndex, range: (usize, usize), cube: &RelCube, best: &mut [f32; VOXELS_PER_FRAME + 1]) {
    const BLOCK: usize = 64;
    let (xs, ys, zs) = (&index.xs[range.0..range.1], &index.ys[range.0..range.1], &index.zs[range.0..range.1]);
    let [cx, cy, cz] = cube.centre;
    let (c, s) = (cube.cos, cube.sin);
    let mut voxel = [0u32; BLOCK];
    let mut d2 = [0f32; BLOCK];
    for ((xb, yb), zb) in xs.chunks(BLOCK).zip(ys.chunks(BLOCK)).zip(zs.chunks(BLOCK)) {
        let m = xb.len().min(yb.len()).min(zb.len());
        for t in 0..m {
            let dx = xb[t] - cx;
            let dy = yb[t] - cy;
            let dz = zb[t] - cz;
            let u = c.mul_add(dx, s * dy);
            let w = c.mul_add(dy, -(s * dx));
            let inside =
                (u.abs() <= CUBE_HALF_EXTENT_M) & (w.abs() <= CUBE_HALF_EXTENT_M) & (dz.abs() <= CUBE_HALF_EXTENT_M);
            let (i, j, k) = (axis_voxel(u), axis_voxel(w), axis_voxel(dz));
            let ex = u - (2 * i - 9) as f32 / 10.0;
            let ey = w - (2 * j - 9) as f32 / 10.0;
            let ez = dz - (2 * k - 9) as f32 / 10.0;
            d2[t] = ex.mul_add(ex, ey.mul_add(ey, ez * ez));
            voxel[t] = if inside { ((i * 10 + j) * 10 + k) as u32 } else { VOXELS_PER_FRAME as u32 };
        }
        for t in 0..m {
            // Branch-free (a select, always stored): which voxel improves is unpredictable.
            let b = &mut best[voxel[t] as usize];
            *b = if d2[t] < *b { d2[t] } else { *b };
        }
    }
}

/// The voxel along one axis whose 0.2 m slab holds yaw-frame coordinate `q` (clamped to 0..=9,
/// so it is a valid index for any finite `q`; only inside points use it).
#[inline(always)]
#[allow(clippy::manual_clamp)] // max/min map NaN to 0; clamp would pass it on to the conversion
fn axis_voxel(q: f32) -> i32 {
    let t = ((q + CUBE_HALF_EXTENT_M) * 5.0).max(0.0).min(9.0);
    // SAFETY: t is in [0, 9] whatever q is (max/min also map NaN to 0), so the conversion is an
    // exact truncation. A saturating `as` costs several instructions per lane here.
    unsafe { t.to_int_unchecked::<i32>() }
}

/// The y-range of a convex polygon inside the band `x0 ≤ x ≤ x1`, `None` when they do not meet.
fn band_y_range(corners: &[(f32, f32); 4], x0: f32, x1: f32) -> Option<(f32, f32)> {
    let mut lo = f32::INFINITY;
    let mut hi = f32::NEG_INFINITY;
    for n in 0..4 {
        let (ax, ay) = corners[n];
        let (bx, by) = corners[(n + 1) % 4];
        if (x0..=x1).contains(&ax) {
            lo = lo.min(ay);
            hi = hi.max(ay);
        }
        for xb in [x0, x1] {
            if (ax - xb) * (bx - xb) < 0.0 {
                let y = ay + (xb - ax) / (bx - ax) * (by - ay);
                lo = lo.min(y);
                hi = hi.max(y);
            }
        }
    }
    (lo <= hi).then_some((lo, hi))
}

/// The definition, literally: for every voxel, the smallest distance to any point of the scene
/// inside the cube (no index), truncated.
pub(crate) fn brute_frame(points: &[[f32; 4]], cube: &RelCube, out: &mut VoxelGrid) {
    let inside: Vec<[f32; 3]> = points
        .iter()
        .filter_map(|p| {
            let (q, inside) = yaw_coords(cube, p);
            inside.then_some(q)
        })
        .collect();
    for i in 0..GRID_DIM {
        for j in 0..GRID_DIM {
            for k in 0..GRID_DIM {
                let best = inside.iter().map(|q| dist2_to_voxel(q, i, j, k)).fold(f32::INFINITY, f32::min);
                out[voxel_index(i, j, k)] = finish(best);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn band_of_an_axis_aligned_square() {
        let sq = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)];
        assert_eq!(band_y_range(&sq, 0.2, 0.3), Some((-1.0, 1.0)));
        assert_eq!(band_y_range(&sq, 1.5, 1.6), None);
        // A diamond (square turned 45°): at x ∈ [0.5, 0.6] the y-range is ±(√2 − 0.5).
        let r = std::f32::consts::SQRT_2;
        let di = [(r, 0.0), (0.0, r), (-r, 0.0), (0.0, -r)];
        let (lo, hi) = band_y_range(&di, 0.5, 0.6).unwrap();
        assert!((hi - (r - 0.5)).abs() < 1e-6 && (lo + (r - 0.5)).abs() < 1e-6, "{lo} {hi}");
    }

    #[test]
    fn axis_voxel_covers_the_borders() {
        assert_eq!(axis_voxel(-1.0), 0);
        assert_eq!(axis_voxel(1.0), 9);
        assert_eq!(axis_voxel(-0.85), 0);
        assert_eq!(axis_voxel(0.05), 5);
        assert_eq!(axis_voxel(-7.0), 0);
        assert_eq!(axis_voxel(30.0), 9);
    }

    #[test]
    fn portable_path_equals_the_dispatched_one_and_brute_force() {
        // The non-AVX2 build of the same code (what CPUs without AVX2/FMA run).
        let pts = crate::synthetic::uniform_box(3000, glam::Vec3::ZERO, glam::Vec3::new(1.8, 1.8, 1.2), 4);
        let index = SceneIndex::new(&pts).unwrap();
        for f in 0..6 {
            let yaw = f as f32 * 1.1;
            let head =
                hmd2_core::Iso3::new(glam::Quat::from_rotation_z(yaw), glam::Vec3::new(0.1 * f as f32, 0.0, 1.0));
            let cube = index.rel_cube(&head, f).unwrap();
            let (mut a, mut b, mut c) = ([0.0; 1000], [0.0; 1000], [0.0; 1000]);
            grid_frame_impl(&index, &cube, &mut a);
            grid_frame(&index, &cube, &mut b);
            brute_frame(&index.points, &cube, &mut c);
            for n in 0..1000 {
                assert!(
                    (a[n] - b[n]).abs() <= 1e-6 && (a[n] - c[n]).abs() <= 1e-6,
                    "{f} {n}: {} {} {}",
                    a[n],
                    b[n],
                    c[n]
                );
            }
        }
    }

    #[test]
    fn offsets_formula_is_the_table() {
        for n in 0..10i32 {
            assert_eq!((2 * n - 9) as f32 / 10.0, crate::VOXEL_OFFSETS_M[n as usize]);
        }
    }
}
