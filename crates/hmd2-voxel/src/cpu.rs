//! CPU paths: the hash-grid path and the brute-force oracle. Both evaluate the recipe of
//! [`crate::cube`] with the same f32 operations.

use crate::cube::{dist2_to_voxel, finish, yaw_coords, RelCube};
use crate::index::{cell_of, SceneIndex, INV_CELL};
use crate::{voxel_index, VoxelGrid, CUBE_HALF_EXTENT_M, GRID_DIM, VOXELS_PER_FRAME};

/// Slack (m) added to every cell range so f32 rounding can never drop a cell that holds a point.
const MARGIN_M: f32 = 0.002;

/// The hash-grid path for one frame.
///
/// Each point inside the cube updates only the voxel whose 0.2 m cell holds it: voxel centres are
/// 0.2 m apart, so along every axis a point is ≥ 0.1 m from every other voxel's centre — at or
/// beyond the truncation. The columns scanned are those the rotated cube's footprint touches, and
/// in each only the run of points between the cube's bottom and top.
pub(crate) fn grid_frame(index: &SceneIndex, cube: &RelCube, out: &mut VoxelGrid) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports FMA, the only feature the function enables.
            unsafe { grid_frame_fma(index, cube, out) };
            return;
        }
    }
    grid_frame_impl(index, cube, out)
}

/// The same code compiled with hardware FMA (otherwise `mul_add` is a libm call).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
unsafe fn grid_frame_fma(index: &SceneIndex, cube: &RelCube, out: &mut VoxelGrid) {
    grid_frame_impl(index, cube, out)
}

#[inline(always)]
fn grid_frame_impl(index: &SceneIndex, cube: &RelCube, out: &mut VoxelGrid) {
    let mut best = [f32::INFINITY; VOXELS_PER_FRAME];
    if !index.is_empty() {
        let [cx, cy, cz] = cube.centre;
        let (c, s) = (cube.cos, cube.sin);
        let h = CUBE_HALF_EXTENT_M;
        // Footprint corners, in order around the square: c ± h·x̂ ± h·ŷ, x̂ = (c, s), ŷ = (−s, c).
        let corners = [(h, h), (-h, h), (-h, -h), (h, -h)].map(|(a, b)| (cx + a * c - b * s, cy + a * s + b * c));
        let half_x = h * (c.abs() + s.abs());
        let zlo = cz - h - MARGIN_M;
        let zhi = cz + h + MARGIN_M;
        let points = &index.points[..];
        for ix in cell_of(cx - half_x - MARGIN_M)..=cell_of(cx + half_x + MARGIN_M) {
            let x0 = ix as f32 / INV_CELL - MARGIN_M;
            let x1 = (ix + 1) as f32 / INV_CELL + MARGIN_M;
            let Some((ylo, yhi)) = band_y_range(&corners, x0, x1) else { continue };
            for iy in cell_of(ylo - MARGIN_M)..=cell_of(yhi + MARGIN_M) {
                let Some((start, count)) = index.column(ix, iy) else { continue };
                let run = &points[start..start + count];
                let a = run.partition_point(|p| p[2] < zlo);
                let b = a + run[a..].partition_point(|p| p[2] <= zhi);
                for p in &run[a..b] {
                    let (q, inside) = yaw_coords(cube, p);
                    if inside {
                        let i = axis_voxel(q[0]);
                        let j = axis_voxel(q[1]);
                        let k = axis_voxel(q[2]);
                        let v = voxel_index(i, j, k);
                        let d2 = dist2_to_voxel(&q, i, j, k);
                        if d2 < best[v] {
                            best[v] = d2;
                        }
                    }
                }
            }
        }
    }
    for (o, b) in out.iter_mut().zip(best.iter()) {
        *o = finish(*b);
    }
}

/// The voxel along one axis whose 0.2 m slab holds yaw-frame coordinate `q ∈ [−1, 1]`.
#[inline(always)]
fn axis_voxel(q: f32) -> usize {
    (((q + CUBE_HALF_EXTENT_M) * 5.0) as usize).min(GRID_DIM - 1)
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
    }
}
