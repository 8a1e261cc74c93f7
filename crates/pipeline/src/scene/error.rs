//! [`SceneError`]: why a scene file was refused, naming the file, the key and the value.

use std::fmt;
use std::path::PathBuf;

/// Why a scene could not be loaded. Every variant names the scene file; those about one
/// setting name its dotted key (`material.mu`, `body[0].radius`) and the value given. A
/// variant that wraps a lower error (`source`) does not repeat it in its own message, so
/// printing the chain (`{:#}` in anyhow, as the CLI does) shows each cause once.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read scene file {}", file.display())]
    Read {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The TOML is malformed or does not fit the schema: a syntax error, an unknown key, a
    /// value of the wrong type, an unknown variant, a missing field. `at` is where in the
    /// file, when the parser says.
    #[error("{}: {}{message}", file.display(), Located(at.as_ref()))]
    Parse {
        file: PathBuf,
        at: Option<Location>,
        message: String,
    },
    /// A `KEY=VALUE` override (`--set`, `--vary`) that does not apply: a key outside the
    /// schema, a value of the wrong type, an index past the end of a list.
    #[error("{}: {key} = {value}: {why}", file.display())]
    Override {
        file: PathBuf,
        key: String,
        value: String,
        why: String,
    },
    /// A value out of its range, or otherwise refused (`version`, material, spacing,
    /// domain, time step, a body's size, a wall's thickness).
    #[error("{}: {key} = {value}: {why}", file.display())]
    Invalid {
        file: PathBuf,
        key: String,
        value: String,
        why: String,
    },
    /// A required part is absent (`body`: no `[[body]]`).
    #[error("{}: {key}: {why}", file.display())]
    Missing {
        file: PathBuf,
        key: String,
        why: String,
    },
    /// A body's mesh file could not be read (`key` is `body[0].path`, `value` the path as
    /// written in the scene); `source` says why.
    #[error("{}: {key} = {value:?}", file.display())]
    MeshRead {
        file: PathBuf,
        key: String,
        value: String,
        #[source]
        source: Box<ooze_mesh::MeshIoError>,
    },
    /// A body's mesh file was read but cannot bound a volume (no triangles, not closed).
    #[error("{}: {key} = {value:?}: {}: {why}", file.display(), mesh.display())]
    MeshUnusable {
        file: PathBuf,
        key: String,
        value: String,
        /// The mesh file as opened (relative to the scene's folder).
        mesh: PathBuf,
        why: String,
    },
    /// The particles would not fit in the memory available.
    #[error(
        "{}: particles.spacing = {spacing} (resolution {resolution}): about {particles:.3e} particles and a grid of {cells:.3e} cells need {:.1} GiB, more than the {:.1} GiB of memory available",
        file.display(),
        need_bytes / GIB,
        available_bytes / GIB
    )]
    TooManyParticles {
        file: PathBuf,
        spacing: f64,
        resolution: f64,
        particles: f64,
        cells: f64,
        need_bytes: f64,
        available_bytes: f64,
    },
}

const GIB: f64 = (1u64 << 30) as f64;

impl SceneError {
    /// The scene file the error is about.
    pub fn file(&self) -> &std::path::Path {
        match self {
            SceneError::Read { file, .. }
            | SceneError::Parse { file, .. }
            | SceneError::Override { file, .. }
            | SceneError::Invalid { file, .. }
            | SceneError::Missing { file, .. }
            | SceneError::MeshRead { file, .. }
            | SceneError::MeshUnusable { file, .. }
            | SceneError::TooManyParticles { file, .. } => file,
        }
    }

    /// The dotted key the error is about, where it is about one.
    pub fn key(&self) -> Option<&str> {
        match self {
            SceneError::Parse { at, .. } => at.as_ref().and_then(|a| a.key.as_deref()),
            SceneError::Override { key, .. }
            | SceneError::Invalid { key, .. }
            | SceneError::Missing { key, .. }
            | SceneError::MeshRead { key, .. }
            | SceneError::MeshUnusable { key, .. } => Some(key),
            SceneError::TooManyParticles { .. } => Some("particles.spacing"),
            SceneError::Read { .. } => None,
        }
    }

    /// A TOML error while parsing `text` (the file's contents) into the schema.
    pub(crate) fn parse(file: &std::path::Path, text: &str, e: &toml::de::Error) -> SceneError {
        let message = e.message().trim_end().to_string();
        // A field missing from the top level comes with a span from the start of the file
        // (the root table), which says nothing about where.
        let top_level = |s: &std::ops::Range<usize>| {
            s.start == 0 && (s.end >= text.trim_end().len() || message.starts_with("missing field"))
        };
        SceneError::Parse {
            file: file.to_path_buf(),
            at: e
                .span()
                .filter(|s| !top_level(s))
                .map(|s| Location::find(text, s.start)),
            message,
        }
    }
}

/// Where in a scene file a parse error is: line and column (from 1), and the key and the
/// value written on that line when it is a `key = value` line (`key` with its section:
/// `material.mu`, `body[0].shape`) or a section header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    pub line: usize,
    pub column: usize,
    pub key: Option<String>,
    pub value: Option<String>,
}

impl Location {
    /// The location of byte `offset` in `text`.
    pub(crate) fn find(text: &str, offset: usize) -> Location {
        let mut offset = offset.min(text.len());
        while !text.is_char_boundary(offset) {
            offset -= 1;
        }
        let start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
        let end = text[offset..].find('\n').map_or(text.len(), |i| offset + i);
        let line = text[start..end].trim();
        let mut section = None;
        let mut counts = std::collections::HashMap::<&str, usize>::new();
        for l in text[..start].lines() {
            if let Some((h, array)) = header(l) {
                section = Some(if array {
                    let n = counts.entry(h).or_insert(0);
                    *n += 1;
                    format!("{h}[{}]", *n - 1)
                } else {
                    h.to_string()
                });
            }
        }
        let (key, value) = if let Some((h, _)) = header(line) {
            (Some(h.to_string()), None)
        } else if let Some((k, v)) = line.split_once('=').filter(|(k, _)| {
            let k = k.trim();
            !k.is_empty() && !k.starts_with('#')
        }) {
            let k = k.trim().trim_matches('"');
            let key = match section {
                Some(s) => format!("{s}.{k}"),
                None => k.to_string(),
            };
            let v = v.trim();
            let v = if v.chars().count() > 60 {
                format!("{}...", v.chars().take(60).collect::<String>())
            } else {
                v.to_string()
            };
            (Some(key), Some(v))
        } else {
            (None, None)
        };
        Location {
            line: text[..start].matches('\n').count() + 1,
            column: text[start..offset].chars().count() + 1,
            key,
            value,
        }
    }
}

/// A section header's name and whether it is an array of tables (`[[body]]`).
fn header(line: &str) -> Option<(&str, bool)> {
    let t = line.trim();
    if let Some(r) = t.strip_prefix("[[") {
        r.split_once("]]").map(|(h, _)| (h.trim(), true))
    } else {
        t.strip_prefix('[')
            .and_then(|r| r.split_once(']'))
            .map(|(h, _)| (h.trim(), false))
    }
}

/// Formats an optional [`Location`] as a prefix: `line 8, column 6: material.mu = "soft": `.
struct Located<'a>(Option<&'a Location>);

impl fmt::Display for Located<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let Some(at) = self.0 else { return Ok(()) };
        write!(f, "line {}, column {}: ", at.line, at.column)?;
        match (&at.key, &at.value) {
            (Some(k), Some(v)) => write!(f, "{k} = {v}: "),
            (Some(k), None) => write!(f, "[{k}]: "),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "version = 1\n\n[material]\nrho0 = 1.0\nmu = \"soft\"\n\n[[body]]\nshape = \"sphere\"\n[[body]]\nshape = \"blob\"\n";

    #[test]
    fn a_location_names_the_line_the_column_the_dotted_key_and_the_value() {
        let at = Location::find(TEXT, TEXT.find("\"soft\"").unwrap());
        assert_eq!(
            at,
            Location {
                line: 5,
                column: 6,
                key: Some("material.mu".into()),
                value: Some("\"soft\"".into()),
            }
        );
        let at = Location::find(TEXT, TEXT.find("\"blob\"").unwrap());
        assert_eq!((at.line, at.key.as_deref()), (10, Some("body[1].shape")));
        assert_eq!(
            Location::find(TEXT, 0).key.as_deref(),
            Some("version"),
            "a top-level key has no section"
        );
        let at = Location::find(TEXT, TEXT.find("material]").unwrap());
        assert_eq!((at.key.as_deref(), at.value), (Some("material"), None));
    }

    #[test]
    fn a_wrong_type_names_file_line_key_value_and_the_parser_message_once() {
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct M {
            rho0: f64,
            mu: f64,
        }
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct F {
            version: u32,
            material: M,
        }
        let text = "version = 1\n[material]\nrho0 = 1.0\nmu = \"soft\"\n";
        let e = toml::from_str::<F>(text).unwrap_err();
        let err = SceneError::parse(std::path::Path::new("s.toml"), text, &e);
        assert_eq!(err.key(), Some("material.mu"));
        let msg = err.to_string();
        assert!(
            msg.starts_with(
                "s.toml: line 4, column 6: material.mu = \"soft\": invalid type: string \"soft\""
            ),
            "{msg}"
        );
        assert_eq!(msg.matches("invalid type").count(), 1, "{msg}");

        let text = "# a comment\nversion = 1\n\n[other]\nx = 1\n";
        let e = toml::from_str::<F>(text).unwrap_err();
        let msg = SceneError::parse(std::path::Path::new("s.toml"), text, &e).to_string();
        assert_eq!(
            msg, "s.toml: missing field `material`",
            "no line for a missing top-level key"
        );
        let text = "version = 1\n[material]\nrho0 = 1.0\n";
        let e = toml::from_str::<F>(text).unwrap_err();
        let err = SceneError::parse(std::path::Path::new("s.toml"), text, &e);
        assert!(err.to_string().ends_with("missing field `mu`"), "{err}");
    }
}
