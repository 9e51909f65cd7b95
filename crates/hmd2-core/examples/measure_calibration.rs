//! Measures `R_device_head` from a real Aria trajectory: head +Z = world up and head +X = the
//! walking direction, both expressed in the device frame and averaged over the walking frames.
//!
//! `cargo run -p hmd2-core --example measure_calibration -- ../shared/data/aria-mps-sample/trajectory/closed_loop_trajectory.csv`
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).ok_or("usage: measure_calibration closed_loop_trajectory.csv")?;
    let t = hmd2_core::io::aria::read_trajectory(Path::new(&path))?;
    let m = hmd2_core::calibration::measure_rotation_device_head(&t)?;
    let q = m.rotation;
    println!("walking frames used: {} of {}", m.walking_frames, m.frames);
    println!("R_device_head columns (head axes in the device frame):");
    for (name, v) in [
        ("head +X (forward)", q * glam::Vec3::X),
        ("head +Y (left)", q * glam::Vec3::Y),
        ("head +Z (up)", q * glam::Vec3::Z),
    ] {
        println!("  {name}: [{:.4}, {:.4}, {:.4}]", v.x, v.y, v.z);
    }
    println!("quaternion xyzw: {:?}", hmd2_core::rotation::quat_to_xyzw(q));
    let d = hmd2_core::rotation::angle_between_rad(q, hmd2_core::calibration::default_rotation_device_head());
    println!("angle to the shipped default: {:.2} deg", d.to_degrees());
    Ok(())
}
