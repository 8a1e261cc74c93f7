//! ooze-io: the file formats of ooze.
//!
//! - [`frame`]: particle frames as binary little-endian PLY (read and write);
//! - [`ply`]: a PLY reader for any file (every numeric type, elements in any order);
//! - [`vtk`]: particle frames as binary VTU, `.pvd` time collections, VTK readers;
//! - [`points`]: particle files of other tools (PLY, VTK legacy, VTU, splashsurf's XYZ);
//! - [`atomic`]: every file ooze writes goes through a temp file and a rename;
//! - [`checkpoint`]: the whole simulation state, for `ooze run --resume`.

pub mod atomic;
pub mod checkpoint;
pub mod frame;
pub mod ply;
pub mod points;
mod scalar;
pub mod vtk;

pub use atomic::write_atomic;
pub use checkpoint::{read_checkpoint_file, write_checkpoint, Checkpoint, CheckpointError};
pub use frame::{read_frame, read_frame_file, write_frame, FrameError, FrameMeta, ParticleFrame};
