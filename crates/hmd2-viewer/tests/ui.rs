//! The window's UI, driven by egui_kittest on lavapipe: play, a layer toggle, keyboard, camera
//! presets, errors.

mod common;

use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use hmd2_viewer::{ViewerApp, ViewerOptions};

fn harness(options: ViewerOptions) -> Harness<'static, ViewerApp> {
    Harness::builder()
        .with_size([1200.0, 800.0])
        .wgpu()
        .build_eframe(move |cc| ViewerApp::new(cc.wgpu_render_state.as_ref(), options))
}

#[test]
fn play_and_a_layer_toggle_and_the_3d_view_draws() {
    if !common::require_gpu() && hmd2_voxel::GpuContext::new().is_err() {
        return eprintln!("no GPU adapter: skipped");
    }
    let dir = tempfile::tempdir().unwrap();
    let Some(seq) = common::fixture_sequence(dir.path()) else {
        return eprintln!("no ../shared data: skipped");
    };
    let motion = seq.join("body/body.bvh");
    let mut h = harness(ViewerOptions { sequence: Some(seq), motion: Some(motion), ..Default::default() });
    h.run_steps(2);
    assert!(h.state().errors.is_empty(), "{:?}", h.state().errors);
    assert!(h.state().recording.is_some() && h.state().bodies.len() == 1);

    // Play: the frame advances with time.
    assert!(!h.state().playing);
    h.get_by_label("Play").click();
    h.run_steps(4);
    assert!(h.state().playing);
    assert!(h.state().frame > 0, "frame {}", h.state().frame);
    h.get_by_label("Pause").click();
    h.run_steps(1);
    assert!(!h.state().playing);

    // A layer toggle.
    assert!(h.state().settings.layers.points);
    h.get_by_label("Points").click();
    h.run_steps(1);
    assert!(!h.state().settings.layers.points);

    // Keyboard: Right steps one frame, Home goes back to 0.
    let f = h.state().frame;
    h.key_press(egui::Key::ArrowRight);
    h.run_steps(1);
    assert_eq!(h.state().frame, f + 1);
    h.key_press(egui::Key::Home);
    h.run_steps(1);
    assert_eq!(h.state().frame, 0);

    // Camera presets: key 2 is the side view (level, the eye 0.4 m above the floor), the
    // `orbit` button goes back to the start framing.
    use hmd2_viewer::camera::{CameraPreset, SIDE_EYE_ABOVE_FLOOR_M};
    let start = h.state().camera;
    h.key_press(egui::Key::Num2);
    h.run_steps(1);
    let (cam, floor) = (h.state().camera, h.state().recording.as_ref().unwrap().floor_z);
    assert_eq!(h.state().camera_preset, CameraPreset::Side);
    assert!(cam.pitch == 0.0 && (cam.eye().z - floor - SIDE_EYE_ABOVE_FLOOR_M).abs() < 1e-5, "{cam:?}");
    h.get_by_label("orbit").click();
    h.run_steps(1);
    assert_eq!(h.state().camera_preset, CameraPreset::Orbit);
    assert_eq!(h.state().camera, start);

    // The help panel lists the shortcuts.
    h.key_press(egui::Key::H);
    h.run_steps(1);
    assert!(h.state().show_help);
    h.get_by_label("play / pause");

    // The 3D view is drawn through the paint callback: the middle of the view is not the
    // background of egui's panels.
    let image = h.render().expect("render");
    if let Some(out) = std::env::var_os("HMD2_VIEWER_UI_PNG") {
        image.save(out).unwrap();
    }
    let px = image.get_pixel(image.width() * 2 / 3, image.height() / 2).0;
    let bg = hmd2_viewer::scene::BACKGROUND.map(|c| (c * 255.0).round() as i32);
    let near_bg = (0..3).all(|c| (px[c] as i32 - bg[c]).abs() <= 24);
    let drawn = image
        .enumerate_pixels()
        .filter(|(x, _, p)| *x > image.width() / 3 && p.0[0] > 200 && p.0[1] > 100 && p.0[1] < 190 && p.0[2] < 90)
        .count();
    assert!(near_bg || drawn > 0, "the 3D view shows neither its background nor the body: {px:?}");
    assert!(drawn > 20, "no body-coloured pixels in the 3D view ({drawn})");
}

#[test]
fn an_unreadable_sequence_is_an_error_in_the_ui_not_a_crash() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no-such-sequence");
    let mut h = Harness::builder().with_size([1000.0, 700.0]).build_eframe(move |cc| {
        ViewerApp::new(
            cc.wgpu_render_state.as_ref(),
            ViewerOptions {
                sequence: Some(missing),
                motion: Some(dir.path().join("missing.glb")),
                ..Default::default()
            },
        )
    });
    h.run_steps(2);
    let errors = h.state().errors.clone();
    assert_eq!(errors.len(), 2, "{errors:?}");
    assert!(errors[0].contains("no-such-sequence"), "{errors:?}");
    assert!(errors[1].contains("missing.glb"), "{errors:?}");
    h.get_by_label_contains("cannot open the sequence");
}

#[test]
fn a_package_that_cannot_generate_is_an_error_in_the_ui() {
    let dir = tempfile::tempdir().unwrap();
    let Some(seq) = common::fixture_sequence(dir.path()) else {
        return eprintln!("no ../shared data: skipped");
    };
    // The motion encoder (the FID feature space) is a package but not a body model.
    let encoder = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/motion-encoder");
    let mut h = Harness::builder().with_size([1000.0, 700.0]).build_eframe(move |cc| {
        ViewerApp::new(
            cc.wgpu_render_state.as_ref(),
            ViewerOptions { sequence: Some(seq), model: Some(encoder), ..Default::default() },
        )
    });
    for _ in 0..200 {
        h.run_steps(1);
        if !h.state().generating() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(!h.state().generating());
    let errors = h.state().errors.clone();
    assert!(errors.iter().any(|e| e.contains("generation failed") && e.contains("motion-encoder")), "{errors:?}");
    assert!(h.state().bodies.is_empty());
    h.get_by_label_contains("generation failed");
}
