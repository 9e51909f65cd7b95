//! Exactness: CPU grid == brute force (and GPU == both) on every voxel, |diff| ≤ 1e-6 m, on random
//! and degenerate scenes; the f32 recipe against an f64 evaluation of the definition.

mod common;

use std::f32::consts::FRAC_PI_2;

#[cfg(feature = "gpu")]
use common::gpu;
use common::{assert_grids_close, assert_in_range, occupied};
use hmd2_core::Iso3;
use hmd2_voxel::glam::{DVec2, DVec3, Quat, Vec3};
use hmd2_voxel::synthetic::{uniform_box, Rng};
use hmd2_voxel::{FrameCube, SceneIndex, VOXEL_OFFSETS_M};

struct Scene {
    name: &'static str,
    points: Vec<Vec3>,
    poses: Vec<Iso3>,
}

fn pose(yaw: f32, pitch: f32, roll: f32, head: Vec3) -> Iso3 {
    Iso3::new(Quat::from_rotation_z(yaw) * Quat::from_rotation_y(pitch) * Quat::from_rotation_x(roll), head)
}

/// Random head poses around `centre` (head 1 m above the cube centre), including straight down/up.
fn random_poses(n: usize, centre: Vec3, spread: f32, seed: u64) -> Vec<Iso3> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|f| {
            let pitch = match f % 6 {
                0 => FRAC_PI_2,
                1 => -FRAC_PI_2,
                _ => rng.range(-1.5, 1.5),
            };
            let head =
                centre + Vec3::new(rng.range(-spread, spread), rng.range(-spread, spread), 1.0 + rng.range(-0.3, 0.3));
            pose(rng.range(-3.2, 3.2), pitch, rng.range(-0.6, 0.6), head)
        })
        .collect()
}

fn scenes() -> Vec<Scene> {
    let mut out = Vec::new();
    for seed in 0..3u64 {
        let centre = Vec3::new(0.3, -0.2, 0.6) + Vec3::splat(seed as f32 * 7.1);
        out.push(Scene {
            name: "random box",
            points: uniform_box(3000, centre, Vec3::new(2.0, 2.0, 1.2), seed),
            poses: random_poses(12, centre, 0.8, seed + 100),
        });
    }
    out.push(Scene { name: "no points", points: vec![], poses: random_poses(4, Vec3::ZERO, 1.0, 7) });
    // All points in the one cell [0.1, 0.2)³, the cube around it at several yaws.
    let mut rng = Rng::new(11);
    let one_cell: Vec<Vec3> = (0..2000)
        .map(|_| Vec3::new(rng.range(0.105, 0.195), rng.range(0.105, 0.195), rng.range(0.105, 0.195)))
        .collect();
    out.push(Scene { name: "one cell", points: one_cell, poses: random_poses(8, Vec3::splat(0.15), 0.5, 12) });
    // A lattice on every cell border (multiples of 0.1 m), cube centred on it with yaw 0, 90°, …
    let mut lattice = Vec::new();
    for a in -12..=12 {
        for b in -12..=12 {
            for c in -12..=12 {
                lattice.push(Vec3::new(a as f32 * 0.1, b as f32 * 0.1, c as f32 * 0.1));
            }
        }
    }
    let mut lattice_poses: Vec<Iso3> =
        [0.0, FRAC_PI_2, -FRAC_PI_2, std::f32::consts::PI, 0.3].iter().map(|&y| pose(y, 0.0, 0.0, Vec3::Z)).collect();
    lattice_poses.push(Iso3::new(Quat::IDENTITY, Vec3::new(0.1, 0.2, 1.1)));
    lattice_poses.extend(random_poses(4, Vec3::ZERO, 0.3, 13));
    out.push(Scene { name: "cell borders", points: lattice, poses: lattice_poses });
    // Points exactly on the cube's faces (yaw 0, dyadic coordinates), and one ulp outside.
    let c = Vec3::new(0.5, 0.25, 0.0);
    let mut faces = Vec::new();
    for t in [-0.875f32, -0.5, -0.0625, 0.25, 0.75] {
        for s in [-0.75f32, 0.125, 0.5] {
            for (x, y, z) in [(1.0, t, s), (-1.0, t, s), (t, 1.0, s), (t, -1.0, s), (t, s, 1.0), (s, t, -1.0)] {
                let p = c + Vec3::new(x, y, z);
                faces.push(p);
                let beyond = |v: f32, inner: f32| if v.abs() == 1.0 { v.next_away(inner) } else { v };
                faces.push(c + Vec3::new(beyond(x, 0.0), beyond(y, 0.0), beyond(z, 0.0)));
                faces.push(c + Vec3::new(x, y, z) * 0.95);
            }
        }
    }
    out.push(Scene { name: "cube faces", points: faces, poses: vec![Iso3::from_translation(c + Vec3::Z)] });
    // The head far from every point.
    out.push(Scene {
        name: "head far away",
        points: uniform_box(500, Vec3::ZERO, Vec3::splat(2.0), 21),
        poses: vec![
            pose(0.4, 0.1, 0.0, Vec3::new(1000.0, -2000.0, 50.0)),
            pose(-2.0, 0.0, 0.3, Vec3::new(0.0, 9000.0, 1.0)),
        ],
    });
    out
}

trait NextAway {
    fn next_away(self, from: f32) -> f32;
}
impl NextAway for f32 {
    /// The next f32 after `self` away from `from`.
    fn next_away(self, from: f32) -> f32 {
        if self > from {
            self.next_up()
        } else {
            self.next_down()
        }
    }
}

#[test]
fn grid_equals_brute_force_on_random_and_degenerate_scenes() {
    for s in scenes() {
        let index = SceneIndex::new(&s.points).unwrap();
        let grid = index.voxelize_batch(&s.poses).unwrap();
        let brute = index.voxelize_batch_brute(&s.poses).unwrap();
        assert_in_range(s.name, &grid);
        assert_grids_close(&format!("{}: grid vs brute", s.name), &grid, &brute);
        // The per-frame API gives the batch's values.
        for (f, p) in s.poses.iter().enumerate() {
            let one = index.voxelize_frame(p).unwrap();
            assert_eq!(&one[..], &grid[f * 1000..(f + 1) * 1000], "{}: frame {f}", s.name);
        }
        match s.name {
            "no points" | "head far away" => assert_eq!(occupied(&grid), 0, "{}", s.name),
            _ => assert!(occupied(&grid) > 0, "{}: no voxel saw a point", s.name),
        }
    }
}

#[test]
fn cube_faces_are_inside_and_one_ulp_beyond_is_not() {
    let c = Vec3::new(0.5, 0.25, 0.0);
    let cube = FrameCube::from_T_world_head(&Iso3::from_translation(c + Vec3::Z));
    assert_eq!(cube.centre_world, c);
    // A lone point on the face x = +1, 0.05 m from voxel (9, 5, 5)'s centre in y and z… is at
    // ≥ 0.1 m from every voxel centre (faces are 0.1 m from the outer centres): the border only
    // matters for points near a centre, so test inclusion with a point just inside the face.
    let inside = SceneIndex::new(&[c + Vec3::new(0.97, 0.1, 0.1)]).unwrap();
    let g = inside.voxelize_frame(&Iso3::from_translation(c + Vec3::Z)).unwrap();
    assert!((g[hmd2_voxel::voxel_index(9, 5, 5)] - 0.07).abs() < 1e-6);
    let beyond = SceneIndex::new(&[c + Vec3::new(1.0f32.next_up(), 0.1, 0.1)]).unwrap();
    let g = beyond.voxelize_frame(&Iso3::from_translation(c + Vec3::Z)).unwrap();
    assert_eq!(occupied(&g[..]), 0);
}

#[test]
fn f32_recipe_matches_the_f64_definition() {
    // Independent of the f32 recipe: voxel centres c + R_yaw·o in f64 world coordinates.
    let centre = Vec3::new(3.3, -1.7, 0.4);
    let points = uniform_box(2500, centre, Vec3::new(1.8, 1.8, 1.1), 5);
    let poses = random_poses(10, centre, 0.5, 6);
    let index = SceneIndex::new(&points).unwrap();
    let grid = index.voxelize_batch(&poses).unwrap();
    for (f, p) in poses.iter().enumerate() {
        let cube = FrameCube::from_T_world_head(p);
        let c = cube.centre_world.as_dvec3();
        let h: DVec2 = cube.heading.as_dvec2();
        let inside: Vec<DVec3> = points
            .iter()
            .map(|q| q.as_dvec3())
            .filter(|q| {
                let d = *q - c;
                let (u, w) = (h.x * d.x + h.y * d.y, -h.y * d.x + h.x * d.y);
                u.abs() <= 1.0 && w.abs() <= 1.0 && d.z.abs() <= 1.0
            })
            .collect();
        for i in 0..10 {
            for j in 0..10 {
                for k in 0..10 {
                    let o = DVec3::new(VOXEL_OFFSETS_M[i] as f64, VOXEL_OFFSETS_M[j] as f64, VOXEL_OFFSETS_M[k] as f64);
                    let v = c + DVec3::new(h.x * o.x - h.y * o.y, h.y * o.x + h.x * o.y, o.z);
                    let best = inside.iter().map(|q| (*q - v).length()).fold(f64::INFINITY, f64::min).min(0.1);
                    let got = grid[f * 1000 + hmd2_voxel::voxel_index(i, j, k)] as f64;
                    assert!((got - best).abs() < 1e-5, "frame {f} voxel ({i},{j},{k}): {got} vs f64 {best}");
                }
            }
        }
    }
}

#[test]
fn looking_straight_down_is_deterministic_and_keeps_the_heading() {
    let points = uniform_box(3000, Vec3::new(0.0, 0.0, 0.0), Vec3::new(2.0, 2.0, 1.0), 9);
    let index = SceneIndex::new(&points).unwrap();
    let head = Vec3::new(0.1, -0.2, 1.0);
    for yaw in [0.0f32, 0.7, -2.5] {
        let level = index.voxelize_frame(&pose(yaw, 0.0, 0.0, head)).unwrap();
        let down = index.voxelize_frame(&pose(yaw, FRAC_PI_2, 0.0, head)).unwrap();
        let again = index.voxelize_frame(&pose(yaw, FRAC_PI_2, 0.0, head)).unwrap();
        assert_eq!(&down[..], &again[..]);
        assert_grids_close("straight down vs level", &down[..], &level[..]);
        let cube = FrameCube::from_T_world_head(&pose(yaw, FRAC_PI_2, 0.0, head));
        assert_eq!(cube.heading, hmd2_core::features::heading(pose(yaw, FRAC_PI_2, 0.0, head).rotation));
        assert!((cube.yaw() - yaw).abs() < 1e-5);
    }
}

#[cfg(feature = "gpu")]
#[test]
fn gpu_equals_cpu_on_random_and_degenerate_scenes() {
    let Some(ctx) = gpu() else { return };
    for s in scenes() {
        let index = SceneIndex::new(&s.points).unwrap();
        let cpu = index.voxelize_batch(&s.poses).unwrap();
        let brute = index.voxelize_batch_brute(&s.poses).unwrap();
        let mut g = ctx.voxelizer(&index).unwrap();
        let gpu = g.voxelize_batch(&s.poses).unwrap();
        assert_grids_close(&format!("{}: gpu vs cpu grid", s.name), &gpu, &cpu);
        assert_grids_close(&format!("{}: gpu vs brute", s.name), &gpu, &brute);
        // The per-frame API, on the same (reused) buffers.
        let one = g.voxelize_frame(&s.poses[0]).unwrap();
        assert_grids_close(&format!("{}: gpu per-frame", s.name), &one[..], &cpu[..1000]);
    }
}

#[cfg(feature = "gpu")]
#[test]
fn gpu_chunked_scans_equal_cpu() {
    let Some(ctx) = gpu() else { return };
    for s in scenes().into_iter().filter(|s| matches!(s.name, "one cell" | "random box" | "cell borders")).take(3) {
        let index = SceneIndex::new(&s.points).unwrap();
        let cpu = index.voxelize_batch(&s.poses).unwrap();
        let mut g = ctx.voxelizer(&index).unwrap();
        g.set_chunk_size(7).unwrap();
        assert!(g.chunks() > 1, "{}: {} chunks", s.name, g.chunks());
        let gpu = g.voxelize_batch(&s.poses).unwrap();
        assert_grids_close(&format!("{}: chunked gpu vs cpu", s.name), &gpu, &cpu);
    }
}
