//! # hmd2-viewer
//!
//! Desktop replay of a recording with the generated body over the SLAM points: eframe + egui for
//! the window, wgpu for the 3D view (an offscreen pass blitted through an egui-wgpu paint
//! callback; shaders in `shaders/viewer_*.wgsl`), and a headless mode that renders one frame to a
//! PNG without a window.
//!
//! Data flow: [`recording::Recording`] (the store: head at 60 Hz, points, ground truth) and the
//! shown [`recording::Body`]s (a motion file, or [`generate`] on a background thread) →
//! [`scene::build_scene`] (layers → lines and spheres) → [`render::SceneRenderer`] → the window
//! ([`app::ViewerApp`]) or a PNG ([`headless`]).
//!
//! ## Units and frames
//! Metres, seconds, radians; the recording's SLAM world, gravity-aligned, **Z up**. The timeline
//! runs in 60 Hz frames of the trajectory; a body is shown at the frame nearest in time
//! (`round(t · fps)`), so motions at other rates line up. Colours are sRGB.

#![warn(missing_docs)]

pub mod app;
pub mod camera;
pub mod error;
pub mod generate;
pub mod headless;
pub mod recording;
pub mod render;
pub mod scene;

pub use app::{ViewerApp, ViewerOptions};
pub use error::{Result, ViewerError};
pub use recording::{Body, Recording};
