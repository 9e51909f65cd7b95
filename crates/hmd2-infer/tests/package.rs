//! Package validation: mismatched packages are refused with a message naming the difference.

mod common;

use std::path::Path;

use common::*;
use hmd2_infer::package::{subject_offsets, ModelPackage, Precision};
use hmd2_infer::{Engine, EngineOptions, InferError};

/// A copy of the tiny package with its manifest edited by `edit`.
fn edited(edit: impl FnOnce(&mut serde_json::Value)) -> (tempfile::TempDir, std::path::PathBuf) {
    let src = data("tiny-diffusion");
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().join("pkg");
    std::fs::create_dir_all(dir.join("golden")).unwrap();
    for f in ["denoiser.onnx", "denoiser_int8.onnx", "pc_encoder.onnx"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(src.join("manifest.json")).unwrap()).unwrap();
    edit(&mut m);
    std::fs::write(dir.join("manifest.json"), serde_json::to_string(&m).unwrap()).unwrap();
    (d, dir)
}

fn refused(dir: &Path) -> String {
    match ModelPackage::open(dir).and_then(|p| Engine::new(p, &EngineOptions::default())) {
        Ok(_) => panic!("package at {} was accepted", dir.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_tiny_packages_are_valid() {
    let p = tiny();
    assert_eq!(p.window(), 32);
    assert_eq!(p.skeleton.len(), 23);
    assert_eq!(p.pc_dim(), 16);
    ModelPackage::open(&data("tiny-regressor")).unwrap();
}

type Edit = Box<dyn FnOnce(&mut serde_json::Value)>;

#[test]
fn mismatches_are_refused_with_the_reason() {
    let cases: Vec<(Edit, &str)> = vec![
        (Box::new(|m| m["feature_version"] = 2.into()), "feature_version 2"),
        (Box::new(|m| m["head_dim"] = 17.into()), "head_dim 17"),
        (Box::new(|m| m["fps"] = 30.into()), "fps 30"),
        (Box::new(|m| m["format"] = "other".into()), "format is `other`"),
        (Box::new(|m| m["format_version"] = 9.into()), "format_version 9"),
        (Box::new(|m| m["motion_dim"] = 132.into()), "motion_dim 132"),
        (Box::new(|m| m["skeleton"]["parents"][3] = 5.into()), "skeleton"),
        (Box::new(|m| m["graphs"]["denoiser"]["file"] = "nope.onnx".into()), "nope.onnx is missing"),
        (Box::new(|m| m["graphs"]["denoiser"]["inputs"][2]["name"] = "head_features".into()), "no input `head`"),
        (Box::new(|m| m["schedule"]["alphas_cumprod"][5] = 0.99999.into()), "strictly decreasing"),
        (
            Box::new(|m| {
                m["graphs"].as_object_mut().unwrap().remove("denoiser_int8");
                m["defaults"]["precision"] = "int8".into();
            }),
            "precision `int8`",
        ),
        (
            // Manifest and graphs disagree on T: only the session check can see it.
            Box::new(|m| {
                m["window"] = 33.into();
                for graph in ["denoiser", "denoiser_int8"] {
                    for g in ["x_t", "head", "pc"] {
                        for i in m["graphs"][graph]["inputs"].as_array_mut().unwrap() {
                            if i["name"] == g {
                                i["shape"][1] = 33.into();
                            }
                        }
                    }
                    m["graphs"][graph]["outputs"][0]["shape"][1] = 33.into();
                }
            }),
            "in the graph, the manifest says",
        ),
    ];
    for (edit, want) in cases {
        let (_d, dir) = edited(edit);
        let msg = refused(&dir);
        assert!(msg.contains(want), "expected `{want}` in: {msg}");
    }
}

#[test]
fn missing_int8_graph_is_an_error_and_missing_manifest_says_what_a_package_is() {
    let (_d, dir) = edited(|m| {
        m["graphs"].as_object_mut().unwrap().remove("denoiser_int8");
    });
    let p = ModelPackage::open(&dir).unwrap();
    let e = Engine::new(p, &EngineOptions { precision: Precision::Int8, ..Default::default() }).unwrap_err();
    assert!(e.to_string().contains("denoiser_int8"), "{e}");
    // With the graph, int8 runs.
    let e = Engine::new(tiny(), &EngineOptions { precision: Precision::Int8, ..Default::default() }).unwrap();
    assert_eq!(e.graph(), "denoiser_int8");
    let d = tempfile::tempdir().unwrap();
    let e = ModelPackage::open(d.path()).unwrap_err();
    assert!(matches!(e, InferError::Package { .. }) && e.to_string().contains("manifest.json"), "{e}");
}

#[test]
fn subject_calibration_file() {
    let p = tiny();
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("calib.json");
    std::fs::write(&f, r#"{"offsets": {"L_Forearm": [0.0, 0.3, 0.0]}, "scale": 2.0}"#).unwrap();
    let o = subject_offsets(&p.skeleton, Some(&f)).unwrap();
    let j = p.skeleton.index_of("L_Forearm").unwrap();
    assert!((o[j] - glam::Vec3::new(0.0, 0.6, 0.0)).length() < 1e-6);
    assert!((o[1] - 2.0 * p.skeleton.joints[1].offset).length() < 1e-6);
    std::fs::write(&f, r#"{"offsets": {"Tail": [0.0, 0.3, 0.0]}}"#).unwrap();
    let e = subject_offsets(&p.skeleton, Some(&f)).unwrap_err();
    assert!(e.to_string().contains("`Tail` is not in skeleton"), "{e}");
    assert_eq!(subject_offsets(&p.skeleton, None).unwrap(), p.skeleton.rest_offsets());
}
