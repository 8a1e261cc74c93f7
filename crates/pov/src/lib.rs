//! ooze-pov: POV-Ray 3.6 scenes from surface meshes, rendering them with POV-Ray, and
//! composing the pictures (contact sheet, the paper's figures, an animated GIF).
//!
//! - [`settings`]: the `[render]` section of a scene file;
//! - [`emit`]: `frame_NNNN.inc`, `scene.pov`, `scene.ini` (writers take `impl Write`);
//! - [`camera`]: camera presets in sim coordinates and the handedness conversion;
//! - [`render`]: running `povray` on one frame;
//! - [`compose`]: contact sheets, labelled figures and GIFs from rendered frames.

pub mod camera;
pub mod colormap;
pub mod compose;
pub mod emit;
pub mod error;
pub mod number;
pub mod povray;
pub mod render;
pub mod settings;
pub mod shapes;

pub use camera::{to_pov, Bounds, Camera};
pub use colormap::ColorBy;
pub use emit::{
    write_frame_inc, write_frame_inc_colored, write_scene_ini, write_scene_pov, IncStats, MeshRef,
};
pub use error::{ComposeError, EmitError, PovError, RenderError, SettingsError};
pub use povray::{povray_available, povray_path, INSTALL_HINT};
pub use render::{render_frame, RenderedFrame};
pub use settings::{CameraPreset, Material, RenderSettings};
