//! `hmd2 retarget` on real files: SAMP (SMPL-X names) and an Xsens MVN export onto the
//! Bandai-Namco skeleton of the shipped models.

use std::path::Path;
use std::process::Command;

fn hmd2() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hmd2"))
}

#[test]
fn real_motions_retarget_onto_the_bandai_skeleton() {
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    let bandai = shared.join("bandai-namco/dataset-2/data/dataset-2_walk_normal_001.bvh.gz");
    let samp = shared.join("samp/motion/CapSession_1_v2_sofa020.bvh.gz");
    let mvn = shared.join("xsens-mvnx-sample/test_mocap.bvh");
    if !bandai.is_file() || !samp.is_file() || !mvn.is_file() {
        eprintln!("skipped: ../shared/data not found");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sofa-on-bandai.bvh");
    let o = hmd2()
        .arg("retarget")
        .arg(&samp)
        .arg("--onto")
        .arg(&bandai)
        .arg("--out")
        .arg(&out)
        .args(["--source-frame", "0", "--onto-frame", "0"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("(21 of 21 joints matched)"), "{stdout}");
    let motion = hmd2_core::io::read_body(&out).unwrap();
    let source = hmd2_core::io::read_body(&samp).unwrap();
    assert_eq!(motion.skeleton.len(), 21);
    assert_eq!(motion.frames(), source.frames());
    // The source subject's body: the pelvis path is the source's (within 1 mm after the BVH's
    // text round trip).
    let (a, b) = (source.global_positions(), motion.global_positions());
    let (ja, jb) = (source.joints(), motion.joints());
    for f in (0..source.frames()).step_by(97) {
        assert!(a[f * ja].distance(b[f * jb]) < 1e-3, "frame {f}");
    }

    // An Xsens MVN export (its own names: LeftUpLeg/LeftLeg/…; reference: the first frames).
    let out2 = tmp.path().join("mvn-on-bandai.bvh");
    let o = hmd2()
        .arg("retarget")
        .arg(&mvn)
        .arg("--onto")
        .arg(&bandai)
        .arg("--out")
        .arg(&out2)
        .args(["--source-frame", "0", "--onto-frame", "0"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // An existing output is not replaced without --force, and an input never is.
    let o = hmd2().arg("retarget").arg(&samp).arg("--onto").arg(&bandai).arg("--out").arg(&out).output().unwrap();
    assert!(!o.status.success());
    let o = hmd2()
        .arg("retarget")
        .arg(&out)
        .arg("--onto")
        .arg(&bandai)
        .arg("--out")
        .arg(&out)
        .arg("--force")
        .output()
        .unwrap();
    assert!(!o.status.success(), "overwrote its own input");
}
