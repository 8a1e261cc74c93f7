//! ooze-pov: POV-Ray 3.6 scenes from surface meshes, and rendering them with POV-Ray.

pub mod povray;
pub mod settings;

pub use povray::{povray_available, povray_path, INSTALL_HINT};
pub use settings::{CameraPreset, Material, RenderSettings};
