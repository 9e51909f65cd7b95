//! Regression tests of issue 27 (hostile input): each builds its minimal input here and checks
//! for a clear error or a counted warning, never a panic, an abort or unbounded memory.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use hmd2_core::error::ErrorKind;
use hmd2_core::io::aria::{read_points_counted, read_points_with, read_trajectory};
use hmd2_core::io::bvh::{parse_bvh, parse_bvh_with, read_bvh, BvhOptions};
use hmd2_core::io::limits::Limits;

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn gz(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

/// A BVH whose root has `n` children (`nested`: a chain of `n` instead), 3 channels each, 2 frames.
fn many_joints_bvh(n: usize, nested: bool) -> String {
    let mut s = String::from("HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n");
    for i in 0..n {
        let name = if i == n / 2 { "Head".to_string() } else { format!("J{i}") };
        s += &format!("JOINT {name}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n");
        if !nested {
            s += "}\n";
        }
    }
    if nested {
        s += "End Site\n{\nOFFSET 0 1 0\n}\n";
        s += &"}\n".repeat(n);
    }
    s += "}\nMOTION\nFrames: 2\nFrame Time: 0.033333\n";
    let line = vec!["0"; 6 + 3 * n].join(" ");
    s += &format!("{line}\n{line}\n");
    s
}

#[test]
fn bvh_with_100k_joints_is_refused_at_the_joint_limit_at_once() {
    for nested in [false, true] {
        let text = many_joints_bvh(100_000, nested);
        let t = Instant::now();
        let e = parse_bvh(&text, Path::new("many.bvh")).unwrap_err();
        assert_eq!(e.kind(), Some(ErrorKind::Limit), "{e}");
        let s = e.to_string();
        assert!(s.contains("many.bvh") && s.contains("max_joints") && s.contains("--max-joints"), "{s}");
        assert!(t.elapsed().as_secs_f64() < 5.0, "{:?}", t.elapsed());
    }
}

#[test]
fn bvh_conversion_is_linear_in_the_joints() {
    // 20k siblings within raised limits: the conversion's per-joint work used to recount every
    // channel (O(joints²), 34 s at 100k).
    let lim = Limits { max_joints: 30_000, max_channels: 100_000, ..Limits::default() };
    let text = many_joints_bvh(20_000, false);
    let t = Instant::now();
    let file = parse_bvh_with(&text, Path::new("siblings.bvh"), &lim).unwrap();
    let m = file.to_motion(&BvhOptions { y_up_to_z_up: true, unit_scale: 0.01 }).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((m.joints(), m.frames()), (20_001, 2));
    assert!(t.elapsed().as_secs_f64() < 20.0, "{:?}", t.elapsed());
}

#[test]
fn bvh_channel_and_frame_counts_beyond_the_limits() {
    let e = parse_bvh("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1000000000000 Xrotation\n", Path::new("c.bvh"))
        .unwrap_err();
    assert_eq!(e.kind(), Some(ErrorKind::Limit), "{e}");
    assert!(e.to_string().contains("max_channels"), "{e}");
    let text = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1000000000000\nFrame Time: 0.01\n0\n";
    let e = parse_bvh(text, Path::new("f.bvh")).unwrap_err();
    assert_eq!(e.kind(), Some(ErrorKind::Limit), "{e}");
    assert!(e.to_string().contains("f.bvh") && e.to_string().contains("max_frames"), "{e}");
}

#[test]
fn a_gzipped_line_without_newline_stops_at_the_line_limit() {
    let d = tempfile::tempdir().unwrap();
    // 8 MiB of digits without a newline, a few KB compressed (the issue's case: 1 GB in 1 MB).
    let mut text = b"uid,graph_uid,px_world,py_world,pz_world,inv_dist_std,dist_std\n".to_vec();
    text.extend(std::iter::repeat_n(b'1', 8 << 20));
    let p = write(d.path(), "semidense_points.csv.gz", &gz(&text));
    let e = read_points_counted(&p).unwrap_err();
    assert_eq!(e.kind(), Some(ErrorKind::Limit), "{e}");
    let s = e.to_string();
    assert!(s.contains("semidense_points.csv.gz") && s.contains("line 2") && s.contains("max_line_bytes"), "{s}");

    let mut traj = TRAJ_HEADER.as_bytes().to_vec();
    traj.extend(std::iter::repeat_n(b'7', 4 << 20));
    let p = write(d.path(), "closed_loop_trajectory.csv", &traj);
    let e = read_trajectory(&p).unwrap_err();
    assert_eq!(e.kind(), Some(ErrorKind::Limit), "{e}");

    let mut bvh = b"HIERARCHY\nROOT a\n".to_vec();
    bvh.extend(std::iter::repeat_n(b'x', 4 << 20));
    let p = write(d.path(), "long.bvh.gz", &gz(&bvh));
    let e = read_bvh(&p).unwrap_err();
    assert_eq!(e.kind(), Some(ErrorKind::Limit), "{e}");
    assert!(e.to_string().contains("long.bvh.gz") && e.to_string().contains("line 3"), "{e}");
}

const TRAJ_HEADER: &str = "tracking_timestamp_us,tx_world_device,ty_world_device,tz_world_device,qx_world_device,qy_world_device,qz_world_device,qw_world_device\n";
const POINTS_HEADER: &str = "uid,graph_uid,px_world,py_world,pz_world,inv_dist_std,dist_std\n";

#[test]
fn outlier_points_are_dropped_and_counted_not_fatal() {
    let d = tempfile::tempdir().unwrap();
    let rows = [
        "1,g,0.5,1.0,1.5,0.0001,0.01",   // kept
        "2,g,1e308,0,0,0.0001,0.01",     // finite as f64, infinite as f32
        "3,g,nan,0,0,0.0001,0.01",       // not finite
        "4,g,1e30,0,0,0.00001,0.001",    // one confident point 1e30 m away
        "5,g,0,0,0,inf,0.01",            // an uncertainty that is not finite
        "6,g,-2.0,0.0,0.25,0.0002,0.02", // kept
    ];
    let p = write(d.path(), "semidense_points.csv", format!("{POINTS_HEADER}{}\n", rows.join("\n")).as_bytes());
    let (pc, dropped) = read_points_counted(&p).unwrap();
    assert_eq!(pc.len(), 2);
    assert_eq!((dropped.not_finite, dropped.too_far), (3, 1));
    let w = dropped.warning(&p).unwrap();
    assert!(w.contains("semidense_points.csv") && w.contains("dropped 4"), "{w}");
    // Every point an outlier: an empty cloud with the count (the run goes on without the scene).
    let p = write(d.path(), "all_bad.csv", format!("{POINTS_HEADER}1,g,nan,0,0,0,0\n").as_bytes());
    let (pc, dropped) = read_points_counted(&p).unwrap();
    assert!(pc.is_empty() && dropped.total() == 1);
    // A number that does not parse is still a broken file.
    let p = write(d.path(), "broken.csv", format!("{POINTS_HEADER}1,g,zero,0,0,0,0\n").as_bytes());
    let e = read_points_counted(&p).unwrap_err();
    assert!(e.kind() == Some(ErrorKind::Syntax) && e.to_string().contains("line 2"), "{e}");
}

#[test]
fn more_points_than_the_limit_is_an_error() {
    let text = format!("{POINTS_HEADER}1,g,0,0,0,0,0\n2,g,0,0,0,0,0\n3,g,0,0,0,0,0\n");
    let lim = Limits { max_points: 2, ..Limits::default() };
    let e = read_points_with(text.as_bytes(), Path::new("p.csv"), &lim).unwrap_err();
    assert_eq!(e.kind(), Some(ErrorKind::Limit), "{e}");
    assert!(e.to_string().contains("max_points") && e.to_string().contains("line 4"), "{e}");
}

#[test]
fn a_trajectory_value_beyond_f32_names_file_and_line() {
    let d = tempfile::tempdir().unwrap();
    let header = TRAJ_HEADER;
    let p = write(
        d.path(),
        "closed_loop_trajectory.csv",
        format!("{header}1000,0,0,0,0,0,0,1\n2000,1e308,0,0,0,0,0,1\n").as_bytes(),
    );
    let e = read_trajectory(&p).unwrap_err();
    assert_eq!(e.kind(), Some(ErrorKind::NotFinite), "{e}");
    let s = e.to_string();
    assert!(s.contains("closed_loop_trajectory.csv") && s.contains("line 3") && s.contains("32-bit"), "{s}");
}

/// A zip archive of stored (uncompressed) entries, as `np.savez` writes it.
fn stored_zip(entries: &[(&str, Vec<u8>)]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut central = Vec::new();
    for (name, data) in entries {
        let mut crc = flate2::Crc::new();
        crc.update(data);
        let offset = out.len() as u32;
        let head = |sig: u32, central: bool| {
            let mut h = sig.to_le_bytes().to_vec();
            if central {
                h.extend(20u16.to_le_bytes());
            }
            h.extend(20u16.to_le_bytes()); // version needed
            h.extend(0u16.to_le_bytes()); // flags
            h.extend(0u16.to_le_bytes()); // stored
            h.extend(0u32.to_le_bytes()); // time, date
            h.extend(crc.sum().to_le_bytes());
            h.extend((data.len() as u32).to_le_bytes());
            h.extend((data.len() as u32).to_le_bytes());
            h.extend((name.len() as u16).to_le_bytes());
            h.extend(0u16.to_le_bytes()); // extra
            if central {
                h.extend([0u8; 6]); // comment length, disk, internal attributes
                h.extend(0u32.to_le_bytes()); // external attributes
                h.extend(offset.to_le_bytes());
            }
            h.extend(name.as_bytes());
            h
        };
        out.extend(head(0x0403_4b50, false));
        out.extend(data);
        central.extend(head(0x0201_4b50, true));
    }
    let cd_offset = out.len() as u32;
    out.extend(&central);
    out.extend(0x0605_4b50u32.to_le_bytes());
    out.extend([0u8; 4]);
    out.extend((entries.len() as u16).to_le_bytes());
    out.extend((entries.len() as u16).to_le_bytes());
    out.extend((central.len() as u32).to_le_bytes());
    out.extend(cd_offset.to_le_bytes());
    out.extend(0u16.to_le_bytes());
    out
}

/// An `.npy` whose header claims `shape` but which holds `values` little-endian f64s.
fn npy(shape: &str, values: &[f64]) -> Vec<u8> {
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut v = b"\x93NUMPY\x01\x00".to_vec();
    v.extend((header.len() as u16).to_le_bytes());
    v.extend(header.as_bytes());
    for x in values {
        v.extend(x.to_le_bytes());
    }
    v
}

#[test]
fn an_npz_header_claiming_10_to_the_12_values_is_an_error_not_an_abort() {
    let d = tempfile::tempdir().unwrap();
    let huge = npy("(1000000000000, 69)", &[0.0; 69]);
    let p = write(
        d.path(),
        "xdata.npz",
        &stored_zip(&[("segment_tXYZ.npy", huge.clone()), ("segment_qWXYZ.npy", npy("(1, 92)", &[0.0; 92]))]),
    );
    let e = hmd2_core::io::nymeria::read_nymeria_xdata(&p).unwrap_err();
    assert_eq!(e.kind(), Some(ErrorKind::Truncated), "{e}");
    assert!(e.to_string().contains("xdata.npz") && e.to_string().contains("segment_tXYZ"), "{e}");
    let p = write(d.path(), "motion.npz", &stored_zip(&[("parents.npy", npy("(1000000000000,)", &[-1.0]))]));
    let e = hmd2_core::io::motion_npz::read_motions_npz(&p).unwrap_err();
    assert_eq!(e.kind(), Some(ErrorKind::Truncated), "{e}");
}

/// A `.glb` with the JSON chunk only.
fn glb(json: &str) -> Vec<u8> {
    let mut j = json.as_bytes().to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut v = b"glTF".to_vec();
    v.extend(2u32.to_le_bytes());
    v.extend((12 + 8 + j.len() as u32).to_le_bytes());
    v.extend((j.len() as u32).to_le_bytes());
    v.extend(0x4E4F_534Au32.to_le_bytes());
    v.extend(j);
    v
}

#[test]
fn a_glb_node_cycle_is_an_error_not_an_endless_walk() {
    let json = r#"{"asset":{"version":"2.0"},"nodes":[{"name":"root","children":[1]},{"name":"a","children":[2]},{"name":"b","children":[1]}]}"#;
    match hmd2_core::io::gltf::glb_to_motion(&glb(json), Path::new("cycle.glb")) {
        Err(e) => assert!(e.to_string().contains("cycle.glb"), "{e}"),
        Ok(m) => panic!("a cycle read as {} joints", m.joints()),
    }
}

#[test]
fn timestamps_near_the_ends_of_i64_never_overflow() {
    let text = format!("{TRAJ_HEADER}-9000000000000000000,0,0,0,0,0,0,1\n9000000000000000000,0,0,0,0,0,0,1\n");
    let t = hmd2_core::io::aria::read_trajectory_from_reader(text.as_bytes(), Path::new("ends.csv")).unwrap();
    assert!((t.duration_s() - 1.8e13).abs() < 1e3, "{}", t.duration_s());
    assert!(t.times_s()[1] > 0.0);
    // Through the file reader, the span limit refuses it, naming the file.
    let d = tempfile::tempdir().unwrap();
    let p = write(d.path(), "closed_loop_trajectory.csv", text.as_bytes());
    let e = read_trajectory(&p).unwrap_err();
    assert_eq!(e.kind(), Some(ErrorKind::Limit), "{e}");
    assert!(e.to_string().contains("closed_loop_trajectory.csv"), "{e}");
}

#[test]
fn an_npy_header_nested_20_deep_is_refused_at_once() {
    // npyz's header parser took 55 s on this 128-byte header (found by the motion_npz fuzz target).
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {} }}", "(1, ".repeat(20));
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    npy.extend((header.len() as u16).to_le_bytes());
    npy.extend(header.as_bytes());
    let d = tempfile::tempdir().unwrap();
    let p = write(d.path(), "motion.npz", &stored_zip(&[("parents.npy", npy)]));
    let t = Instant::now();
    let e = hmd2_core::io::motion_npz::read_motions_npz(&p).unwrap_err();
    assert!(e.to_string().contains("nests brackets") && e.to_string().contains("parents"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 1.0, "{:?}", t.elapsed());
}

#[test]
fn a_glb_channel_with_an_unknown_target_path_is_an_error_not_a_panic() {
    // gltf 1.4.1 unwrapped the invalid path inside read_outputs (found by the glb fuzz target).
    let json = r#"{"asset":{"version":"2.0"},"nodes":[{"name":"Hips"}],"accessors":[{"componentType":5126,"count":1,"type":"SCALAR"}],"animations":[{"samplers":[{"input":0,"output":0}],"channels":[{"sampler":0,"target":{"node":0,"path":"rotatiom"}}]}]}"#;
    let e = hmd2_core::io::gltf::glb_to_motion(&glb(json), Path::new("path.glb")).unwrap_err();
    assert!(e.to_string().contains("path.glb"), "{e}");
}
