//! `hmd2 --max-…` (docs/design.md §8): the options reach the readers, errors name the limit and
//! the option, outliers are a warning on stderr, `--samples` beyond the limit fails at once.

use std::process::Command;

fn hmd2() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hmd2"))
}

const BVH: &str = "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\nJOINT Spine\n{\nOFFSET 0 10 0\nCHANNELS 3 Zrotation Xrotation Yrotation\nJOINT Head\n{\nOFFSET 0 10 0\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 5 0\n}\n}\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.033333\n0 90 0 0 0 0 0 0 0 0 0 0\n";

#[test]
fn max_joints_is_an_option_of_every_subcommand() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("three.bvh");
    std::fs::write(&p, BVH).unwrap();
    let o = hmd2().args(["inspect", "--max-joints", "2"]).arg(&p).env("RUST_BACKTRACE", "0").output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("three.bvh") && err.contains("max_joints") && err.contains("--max-joints"), "{err}");
    // Before the subcommand too, and raised it reads.
    let o = hmd2().args(["--max-joints", "3", "inspect"]).arg(&p).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn outlier_points_are_a_warning_on_stderr() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("semidense_points.csv");
    let rows = "uid,graph_uid,px_world,py_world,pz_world,inv_dist_std,dist_std\n1,g,1,2,3,0.0001,0.01\n2,g,1e30,0,0,0.0001,0.01\n3,g,1e308,0,0,0.0001,0.01\n";
    std::fs::write(&p, rows).unwrap();
    let o = hmd2().arg("inspect").arg(&p).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("dropped 2 point(s)") && err.contains("1 not finite, 1 farther"), "{err}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("raw points: 1"));
}

#[test]
fn samples_beyond_the_limit_fail_before_any_work() {
    let d = tempfile::tempdir().unwrap();
    // The sequence does not even exist: the sample count is checked first.
    let o = hmd2()
        .args(["infer", "--samples", "10000", "--out"])
        .arg(d.path().join("x.glb"))
        .arg("--sequence")
        .arg(d.path().join("no-such-sequence"))
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("samples 10000 exceeds the limit of 100") && err.contains("--max-samples"), "{err}");
}

/// Output safety (docs/design.md §8) of `hmd2 dataset`: never into its mocap input folder.
#[test]
fn dataset_output_inside_the_mocap_folder_is_refused_before_any_clip() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("clip.bvh"), BVH).unwrap();
    let o = hmd2()
        .args(["dataset", "--bvh"])
        .arg(d.path())
        .arg("--out")
        .arg(d.path().join("built"))
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("inside the input folder"), "{err}");
    assert!(!d.path().join("built").exists());
}
