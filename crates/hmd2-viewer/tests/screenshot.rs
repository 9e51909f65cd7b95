//! The headless renderer draws the fixture like the stored reference image (lavapipe in CI).

mod common;

use std::path::Path;

use hmd2_viewer::headless::{mean_abs_diff, Headless};
use hmd2_viewer::recording::{load_motion_file, Recording};
use hmd2_viewer::scene::{ViewSettings, BACKGROUND};

/// Mean absolute difference (0–255 levels over RGB) allowed against the reference: rasterisers
/// differ in line and edge pixels, not in the picture.
const MAX_MEAN_DIFF: f64 = 1.5;
const SIZE: [u32; 2] = [320, 240];
const FRAME: usize = 60;

#[test]
fn fixture_frame_matches_the_reference_image() {
    let dir = tempfile::tempdir().unwrap();
    let Some(seq) = common::fixture_sequence(dir.path()) else {
        return eprintln!("no ../shared data: skipped");
    };
    let mut headless = match Headless::new() {
        Ok(h) => h,
        Err(e) if !common::require_gpu() => return eprintln!("no GPU adapter ({e}): skipped"),
        Err(e) => panic!("HMD2_REQUIRE_GPU is set but no adapter: {e}"),
    };
    let rec = Recording::load(&seq).unwrap();
    let bodies = load_motion_file(&seq.join("body/body.bvh")).unwrap();
    let mut settings = ViewSettings::default();
    settings.layers.ground_truth = false;
    settings.layers.voxels = true;
    let image = headless.render(&rec, &bodies, FRAME, SIZE, &settings, None).unwrap();

    // The picture is not empty: points, body, grid and voxels cover part of it.
    let bg = BACKGROUND.map(|c| (c * 255.0).round() as i32);
    let drawn = image.pixels().filter(|p| (0..3).any(|c| (p.0[c] as i32 - bg[c]).abs() > 8)).count();
    let fraction = drawn as f64 / (SIZE[0] * SIZE[1]) as f64;
    assert!(fraction > 0.03, "only {:.1} % of the pixels are drawn", 100.0 * fraction);

    let reference = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fixture_frame60.png");
    if std::env::var_os("UPDATE_REFERENCE").is_some() {
        image.save(&reference).unwrap();
        eprintln!("wrote {} on {}", reference.display(), headless.adapter_name());
        return;
    }
    let expected = image::open(&reference)
        .unwrap_or_else(|e| panic!("{}: {e} (create it with UPDATE_REFERENCE=1)", reference.display()))
        .to_rgba8();
    let diff = mean_abs_diff(&image, &expected).expect("same size");
    if diff > MAX_MEAN_DIFF {
        let out = std::env::temp_dir().join("hmd2-viewer-fixture_frame60.actual.png");
        let _ = image.save(&out);
        panic!("mean difference {diff:.2} > {MAX_MEAN_DIFF} levels; this render is in {}", out.display());
    }
    // The comparison can fail: another frame (the body and trail have moved) is far from it.
    let other = headless.render(&rec, &bodies, FRAME + 90, SIZE, &settings, None).unwrap();
    let moved = mean_abs_diff(&other, &expected).unwrap();
    assert!(moved > 2.0 * MAX_MEAN_DIFF, "frame {} differs by only {moved:.2}", FRAME + 90);
}
