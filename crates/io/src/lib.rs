//! ooze-io: the file formats of ooze.
//!
//! - particle frames as binary little-endian PLY ([`write_frame`], [`read_frame_file`]);
//! - a PLY reader for any file, every numeric type, elements in any order
//!   ([`parse_ply_header`], [`read_ply_columns`]; the mesh reader uses it);
//! - particle frames as binary VTU, `.pvd` time collections ([`write_frame_vtu`],
//!   [`write_pvd`]) and surfaces as VTP ([`write_surface_vtp`]);
//! - particle files of other tools: PLY, VTK legacy, VTU, splashsurf's XYZ
//!   ([`read_points_file`], [`write_xyz`]);
//! - every file ooze writes goes through a temp file and a rename ([`write_atomic`]);
//! - the whole simulation state, for `ooze run --resume` ([`write_checkpoint`],
//!   [`read_checkpoint_file`]).

// Modules are private; what a user of the crate needs is re-exported below (the facade).
mod atomic;
mod checkpoint;
mod frame;
mod ply;
mod points;
mod scalar;
mod vtk;

// Atomic writes (a temporary file and a rename) and the clean-up of a killed one's leftovers.
pub use atomic::{remove_stale_temps, write_atomic};
// The checkpoint file.
pub use checkpoint::{
    read_checkpoint_file, scene_hash, write_checkpoint, Checkpoint, CheckpointError,
};
// Particle frames (binary PLY), and VTK output.
pub use frame::{read_frame, read_frame_file, write_frame, FrameError, FrameMeta, ParticleFrame};
pub use vtk::{write_frame_vtu, write_pvd, write_surface_vtp};
// Other tools' particle files (PLY, VTK legacy, VTU, XYZ).
pub use points::{read_points, read_points_file, write_xyz, PointFormat};
pub use vtk::PointSet;
// The general PLY reader (any numeric type, elements in any order), which the mesh reader
// shares.
pub use ply::{
    parse_header as parse_ply_header, read_columns as read_ply_columns, Column as PlyColumn,
    PlyError, PlyHeader, PropertyKind as PlyPropertyKind,
};
