//! ooze-pov: POV-Ray 3.6 scenes from surface meshes, rendering them with POV-Ray, and
//! composing the pictures (contact sheet, the paper's figures, an animated GIF).
//!
//! - [`RenderSettings`]: the `[render]` section of a scene file;
//! - [`write_frame_inc`], [`write_scene_pov`], [`write_scene_ini`]: `frame_NNNN.inc`,
//!   `scene.pov`, `scene.ini` (writers take `impl Write`);
//! - [`Camera`]: camera presets in sim coordinates and the handedness conversion;
//! - [`render_frame`]: running `povray` on one frame;
//! - [`contact_sheet_with_legend`], [`figure`], [`write_gif`]: contact sheets, labelled
//!   figures and GIFs from rendered frames.

// Modules are private; what a user of the crate needs is re-exported below (the facade).
mod camera;
mod colormap;
mod compose;
mod emit;
mod error;
mod number;
mod povray;
mod render;
mod settings;
mod shapes;

pub use camera::{to_pov, Bounds, Camera};
pub use colormap::{level as color_level, ColorBy};
pub use compose::{
    contact_sheet_with_legend, decode_rgb, encode_png, figure, load_rgb, write_gif, FigureRow,
    Legend, FONT_BYTES,
};
pub use emit::{
    material_text, write_frame_inc, write_frame_inc_colored, write_scene_ini, write_scene_pov,
    IncStats, MeshRef, BACKGROUND,
};
pub use error::{ComposeError, EmitError, PovError, RenderError, SettingsError};
/// The triangle mesh (`ooze_sim::Mesh`, the same type), and two test shapes.
pub use ooze_sim::Mesh;
pub use povray::{povray_available, povray_path, INSTALL_HINT};
pub use render::{povray_args, render_frame, RenderedFrame};
pub use settings::{CameraPreset, Material, RenderSettings};
pub use shapes::{cuboid, uv_sphere};
