//! Property tests of the definition (CPU grid path, checked against brute force): values in
//! [0, 0.1]; 0 at a voxel centre that holds a point; adding points never increases a value;
//! pitch and roll never change the grid.

mod common;

use common::{assert_grids_close, assert_in_range};
use hmd2_core::Iso3;
use hmd2_voxel::glam::{Quat, Vec3};
use hmd2_voxel::{voxel_index, FrameCube, SceneIndex, VOXELS_PER_FRAME};
use proptest::prelude::*;

fn arb_point() -> impl Strategy<Value = Vec3> {
    (-1.6f32..1.6, -1.6f32..1.6, -1.2f32..1.2).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn arb_points(max: usize) -> impl Strategy<Value = Vec<Vec3>> {
    prop::collection::vec(arb_point(), 0..max)
}

/// A head near the scene: yaw anywhere, pitch/roll moderate or exactly straight down.
fn arb_pose() -> impl Strategy<Value = Iso3> {
    (-3.2f32..3.2, prop_oneof![-1.4f32..1.4, Just(std::f32::consts::FRAC_PI_2)], -0.8f32..0.8, arb_point()).prop_map(
        |(yaw, pitch, roll, p)| {
            let q = Quat::from_rotation_z(yaw) * Quat::from_rotation_y(pitch) * Quat::from_rotation_x(roll);
            Iso3::new(q, p * 0.5 + Vec3::Z)
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn values_are_in_range_and_equal_brute_force(points in arb_points(400), pose in arb_pose()) {
        let index = SceneIndex::new(&points).unwrap();
        let g = index.voxelize_frame(&pose).unwrap();
        assert_in_range("grid", &g[..]);
        let b = index.voxelize_frame_brute(&pose).unwrap();
        assert_grids_close("grid vs brute", &g[..], &b[..]);
    }

    #[test]
    fn a_point_at_a_voxel_centre_gives_zero(
        points in arb_points(200), pose in arb_pose(), i in 0usize..10, j in 0usize..10, k in 0usize..10,
    ) {
        let centre = FrameCube::from_T_world_head(&pose).voxel_centre_world(i, j, k);
        let mut pts = points;
        pts.push(centre);
        let index = SceneIndex::new(&pts).unwrap();
        let g = index.voxelize_frame(&pose).unwrap();
        prop_assert!(g[voxel_index(i, j, k)] <= 1e-6, "{}", g[voxel_index(i, j, k)]);
        let b = index.voxelize_frame_brute(&pose).unwrap();
        prop_assert!(b[voxel_index(i, j, k)] <= 1e-6);
    }

    #[test]
    fn adding_points_never_increases_a_value(a in arb_points(250), extra in arb_points(250), pose in arb_pose()) {
        // Same origin for both scenes, so each point's f32 scene coordinates are identical.
        let origin = Vec3::new(0.0, 0.0, 0.0);
        let mut both = a.clone();
        both.extend_from_slice(&extra);
        let ga = SceneIndex::with_origin(&a, origin).unwrap().voxelize_frame(&pose).unwrap();
        let gb = SceneIndex::with_origin(&both, origin).unwrap().voxelize_frame(&pose).unwrap();
        for n in 0..VOXELS_PER_FRAME {
            prop_assert!(gb[n] <= ga[n], "voxel {n}: {} > {}", gb[n], ga[n]);
        }
        // With an automatic origin (it moves with the bounding box) up to f32 rounding.
        let ga = SceneIndex::new(&a).unwrap().voxelize_frame(&pose).unwrap();
        let gb = SceneIndex::new(&both).unwrap().voxelize_frame(&pose).unwrap();
        for n in 0..VOXELS_PER_FRAME {
            prop_assert!(gb[n] <= ga[n] + 1e-6, "voxel {n}: {} > {}", gb[n], ga[n]);
        }
    }

    #[test]
    fn pitch_and_roll_do_not_change_the_grid(
        points in arb_points(400), yaw in -3.2f32..3.2, pitch in -1.4f32..1.4, roll in -1.5f32..1.5, p in arb_point(),
    ) {
        // Outside the looking-down fallback (|forward_xy| ≥ 0.1, i.e. |pitch| < ~84°) the
        // heading is the yaw exactly; inside it the head's up axis decides (hmd2-core §6.3).
        let head = p * 0.5 + Vec3::Z;
        let index = SceneIndex::new(&points).unwrap();
        let level = index.voxelize_frame(&Iso3::new(Quat::from_rotation_z(yaw), head)).unwrap();
        let q = Quat::from_rotation_z(yaw) * Quat::from_rotation_y(pitch) * Quat::from_rotation_x(roll);
        let tilted = index.voxelize_frame(&Iso3::new(q, head)).unwrap();
        // Headings agree to a few ulp; allow the distances the same few ulp of slack.
        for n in 0..VOXELS_PER_FRAME {
            prop_assert!((level[n] - tilted[n]).abs() <= 1e-5, "voxel {n}: {} vs {}", level[n], tilted[n]);
        }
    }
}
