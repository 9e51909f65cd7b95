//! Reads one input file with the reader its name selects, as `hmd2 inspect` does, and prints
//! what it holds or the error: the command docs/design.md §8's peak-memory table measures
//! (`/usr/bin/time -v target/release/examples/read_input FILE`).
//!
//! Names: `*trajectory*.csv[.gz]`, `*points*.csv[.gz]`, `.bvh[.gz]`, `.mvnx[.gz]`, `xdata.npz`
//! (Nymeria), other `.npz` (hmd2 motions), `.glb`.

use std::path::Path;

use hmd2_core::io::{aria, gltf, motion_npz, read_body};

fn main() {
    let Some(arg) = std::env::args().nth(1) else {
        eprintln!("usage: read_input FILE");
        std::process::exit(2);
    };
    let path = Path::new(&arg);
    let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let result: Result<String, hmd2_core::Error> = if name.contains("trajectory") {
        aria::read_trajectory(path).map(|t| format!("{} poses, {:.3} s", t.len(), t.duration_s()))
    } else if name.contains("points") {
        aria::read_points_counted(path).map(|(pc, d)| format!("{} points, {} dropped", pc.len(), d.total()))
    } else if name.ends_with(".glb") {
        gltf::read_glb(path).map(|m| format!("{} joints × {} frames", m.joints(), m.frames()))
    } else if name.ends_with(".npz") && name != "xdata.npz" {
        motion_npz::read_motions_npz(path).map(|ms| format!("{} motions", ms.len()))
    } else {
        read_body(path).map(|m| format!("{} joints × {} frames", m.joints(), m.frames()))
    };
    match result {
        Ok(s) => println!("{}: {s}", path.display()),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
