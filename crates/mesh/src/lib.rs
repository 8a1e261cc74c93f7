//! ooze-mesh: surfaces from particle frames.
//!
//! The colour field of a frame (Müller, Charypar & Gross 2003) is splatted onto a sparse grid
//! around the particles and triangulated by marching cubes into a closed, welded mesh; two
//! meshes can be compared (Hausdorff and mean surface distance, area, volume).

pub mod settings;

pub use settings::{MeshFormat, MeshSettings};
