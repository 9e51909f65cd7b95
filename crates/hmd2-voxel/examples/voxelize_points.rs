//! Voxelizes the SLAM points around a head pose on the CPU and prints the grid as ten horizontal
//! slices (k = 0 at the bottom of the cube): `#` a point within 2 cm of the voxel centre, `+`
//! within 6 cm, `.` within 10 cm, blank for nothing within 0.1 m.
//!
//! `cargo run -p hmd2-voxel --example voxelize_points -- [SEQUENCE_DIR [FRAME]]`
//!
//! With a sequence folder (e.g. `../shared/data/aria-mps-sample`) it uses the sequence's points
//! and its head pose at 60 Hz frame FRAME (default: the middle one); without one, a synthetic
//! room from [`hmd2_voxel::synthetic`] and a head 1.6 m above its floor.
#![allow(non_snake_case)]

use std::path::Path;

use hmd2_core::io::aria::ConfidenceFilter;
use hmd2_core::{Iso3, Sequence, ENGINE_FPS};
use hmd2_voxel::glam::{Quat, Vec3};
use hmd2_voxel::{synthetic, voxel_index, FrameCube, SceneIndex, GRID_DIM, TRUNCATION_M};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (points, T_world_head) = match args.first() {
        Some(dir) => {
            let seq = Sequence::load(Path::new(dir))?;
            let points = seq.points.as_ref().ok_or("the sequence has no SLAM points")?;
            let (_, poses) = seq.T_world_head_at(ENGINE_FPS)?;
            let frame = match args.get(1) {
                Some(f) => f.parse::<usize>()?,
                None => poses.len() / 2,
            };
            let pose = *poses.get(frame).ok_or_else(|| format!("frame {frame} of {}", poses.len()))?;
            println!("{}: frame {frame} of {}", seq.name, poses.len());
            (points.filtered(ConfidenceFilter::default()), pose)
        }
        None => {
            let points = synthetic::building(20_000, 1);
            let side = synthetic::building_side_m(points.len());
            println!("synthetic building, {side:.1} m square");
            (points, Iso3::new(Quat::from_rotation_z(0.5), Vec3::new(side / 2.0, side / 2.0, 1.6)))
        }
    };

    let index = SceneIndex::new(&points)?; // once per scene
    let grid = index.voxelize_frame(&T_world_head)?; // one frame, CPU
    let cube = FrameCube::from_T_world_head(&T_world_head);
    let p = T_world_head.translation;
    println!(
        "{} points, {} columns; head at ({:.2}, {:.2}, {:.2}) m, yaw {:.0}°; cube centre z = {:.2} m",
        index.len(),
        index.column_count(),
        p.x,
        p.y,
        p.z,
        cube.yaw().to_degrees(),
        cube.centre_world.z
    );
    let occupied = grid.iter().filter(|&&v| v < TRUNCATION_M).count();
    println!("{occupied} of {} voxels have a point within {TRUNCATION_M} m", grid.len());

    // One line per k; each |…| group is one i (yaw-frame x, back to front), and inside it the
    // characters run from j = 9 (the head's left) to j = 0 (its right).
    for k in (0..GRID_DIM).rev() {
        let z = cube.voxel_centre_world(0, 0, k).z;
        let rows: Vec<String> = (0..GRID_DIM)
            .map(|i| {
                (0..GRID_DIM)
                    .rev()
                    .map(|j| match grid[voxel_index(i, j, k)] {
                        d if d <= 0.02 => '#',
                        d if d <= 0.06 => '+',
                        d if d < TRUNCATION_M => '.',
                        _ => ' ',
                    })
                    .collect()
            })
            .collect();
        println!("k = {k} (z = {z:5.2} m) |{}|", rows.join("|"));
    }
    Ok(())
}
