//! ooze-mesh: surfaces from particle frames.
//!
//! The colour field of a frame (Müller, Charypar & Gross 2003) is splatted onto a sparse grid
//! around the particles ([`field`]) and triangulated by marching cubes into a closed, welded
//! mesh ([`marching`]); meshes are written as PLY and STL ([`io`]) and compared
//! ([`compare`]: Hausdorff and mean surface distance, area, volume).

pub mod field;
pub mod marching;
pub mod mesh;
pub mod settings;
pub mod table;

pub use mesh::{Mesh, Topology};
pub use settings::{MeshFormat, MeshSettings};
