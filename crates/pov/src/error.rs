//! Errors of the POV-Ray stage: one enum per step, folded into [`PovError`].

use std::path::PathBuf;

/// A refused `[render]` setting: its dotted key, its value as given, and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{key} = {value}: {reason}")]
pub struct SettingsError {
    pub key: String,
    pub value: String,
    pub reason: String,
}

impl SettingsError {
    pub fn new(
        key: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        SettingsError {
            key: key.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// Why a mesh could not be written as a POV-Ray `mesh2`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EmitError {
    #[error("vertex {index} is not finite: {value:?}")]
    NonFiniteVertex { index: usize, value: [f32; 3] },
    #[error("vertex {index} is too far from the origin for {decimals} decimals: {value:?}")]
    VertexOutOfRange {
        index: usize,
        value: [f32; 3],
        decimals: u8,
    },
    #[error("triangle {triangle} refers to vertex {index}, but the mesh has {vertices} vertices")]
    IndexOutOfRange {
        triangle: usize,
        index: u32,
        vertices: usize,
    },
    #[error(
        "the mesh has {normals} normals for {vertices} vertices (want one per vertex, or none)"
    )]
    NormalCount { normals: usize, vertices: usize },
    #[error("{levels} colour levels for {vertices} vertices")]
    LevelCount { levels: usize, vertices: usize },
    #[error(transparent)]
    Settings(#[from] SettingsError),
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

/// Why POV-Ray could not render a frame.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    #[error("povray is not installed (not found on PATH): {}", crate::INSTALL_HINT)]
    NotInstalled,
    #[error("cannot start {program}")]
    Spawn {
        program: PathBuf,
        source: std::io::Error,
    },
    #[error("povray failed on frame {frame} (exit status {status}):\n{message}")]
    Failed {
        frame: u32,
        status: String,
        message: String,
    },
    #[error("povray reported success on frame {frame} but wrote no image in {dir}\n{message}")]
    NoOutput {
        frame: u32,
        dir: PathBuf,
        message: String,
    },
    #[error("cannot read povray's image for frame {frame} in {dir}")]
    Io {
        frame: u32,
        dir: PathBuf,
        source: std::io::Error,
    },
}

/// Why a contact sheet, figure or GIF could not be composed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ComposeError {
    #[error("nothing to compose: {0}")]
    Empty(String),
    #[error("{path}: not a readable image: {message}")]
    Image { path: PathBuf, message: String },
    #[error("cannot encode {what}: {message}")]
    Encode { what: String, message: String },
}

/// Any error of ooze-pov.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PovError {
    #[error(transparent)]
    Emit(#[from] EmitError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Compose(#[from] ComposeError),
}
