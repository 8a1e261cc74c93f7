//! Particle frames: binary little-endian PLY, one `vertex` element per particle.
//!
//! Properties, all `float`: `x y z` (m), `vx vy vz` (m/s), `density` (kg/m^3),
//! `mass` (kg), `strain` (Frobenius norm of the elastic strain epsE, dimensionless; 0 when
//! the scene has no elasticity). The header carries what a reader needs to rebuild the
//! colour field with the simulation's own kernel, as `comment ooze_KEY VALUE` lines:
//! `ooze_frame`, `ooze_time` (s), `ooze_kernel` (`cubic_spline` | `wendland_c2`),
//! `ooze_h` (smoothing length, m), `ooze_spacing` (initial particle spacing, m),
//! `ooze_rho0` (kg/m^3). splashsurf and ParaView read the file as a point cloud.

use ooze_sim::kernel::KernelKind;
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{
    Addable, ElementDef, Encoding, Ply, Property, PropertyAccess, PropertyAccessResult,
    PropertyDef, PropertyType, ScalarType,
};
use ply_rs_bw::writer::Writer;
use std::io::{self, BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

/// The per-vertex properties of a frame, in file order.
pub const PROPERTIES: [&str; 9] = ["x", "y", "z", "vx", "vy", "vz", "density", "mass", "strain"];

/// What a frame's header says about the run that wrote it.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameMeta {
    /// Frame number (0 = initial state).
    pub frame: u32,
    /// Simulated time (s).
    pub time: f64,
    /// The kernel the simulation used.
    pub kernel: KernelKind,
    /// Smoothing length h (m); the kernel support is 2h.
    pub h: f32,
    /// Initial particle spacing (m).
    pub spacing: f32,
    /// Rest density (kg/m^3).
    pub rho0: f32,
}

/// One particle frame, struct of arrays, in particle-id order.
#[derive(Clone, Debug, PartialEq)]
pub struct ParticleFrame {
    pub meta: FrameMeta,
    pub positions: Vec<[f32; 3]>,
    pub velocities: Vec<[f32; 3]>,
    pub densities: Vec<f32>,
    pub masses: Vec<f32>,
    /// Frobenius norm of the elastic strain.
    pub strain: Vec<f32>,
}

impl ParticleFrame {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.positions.len()
    }
    /// True when the frame holds no particle.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

/// Why a frame could not be read.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    #[error("{path}: cannot read")]
    Io { path: PathBuf, source: io::Error },
    #[error("{path}: not a valid PLY file: {message}")]
    Ply { path: PathBuf, message: String },
    #[error("{path}: no `vertex` element")]
    NoVertexElement { path: PathBuf },
    #[error("{path}: vertex property `{property}` is missing or not `float`")]
    MissingProperty {
        path: PathBuf,
        property: &'static str,
    },
    #[error("{path}: header comment `ooze_{key}` is missing or has a bad value {value:?}")]
    BadMeta {
        path: PathBuf,
        key: &'static str,
        value: String,
    },
    #[error("{path}: truncated: header promises {expected} particles, file holds {found}")]
    Truncated {
        path: PathBuf,
        expected: usize,
        found: usize,
    },
    #[error("{path}: cannot read the {expected} particles the header promises: {message}")]
    BadPayload {
        path: PathBuf,
        expected: usize,
        message: String,
    },
    #[error(
        "{path}: element `{first}` comes before `vertex`: a frame's first element is `vertex`"
    )]
    VertexNotFirst { path: PathBuf, first: String },
    #[error("{path}: particle {index} has a non-finite {property}")]
    NonFinite {
        path: PathBuf,
        index: usize,
        property: &'static str,
    },
}

#[derive(Default)]
struct Row([f32; 9]);

impl PropertyAccess for Row {
    fn new() -> Self {
        Row::default()
    }
    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        if let (Some(i), Property::Float(v)) =
            (PROPERTIES.iter().position(|p| *p == name), property)
        {
            self.0[i] = v;
            PropertyAccessResult::Set
        } else {
            PropertyAccessResult::Ignored
        }
    }
    fn get_float(&self, name: &str) -> Option<f32> {
        PROPERTIES
            .iter()
            .position(|p| *p == name)
            .map(|i| self.0[i])
    }
}

fn meta_comments(meta: &FrameMeta) -> Vec<String> {
    vec![
        "written by ooze".to_string(),
        format!("ooze_frame {}", meta.frame),
        format!("ooze_time {:e}", meta.time),
        format!("ooze_kernel {}", meta.kernel.name()),
        format!("ooze_h {:e}", meta.h),
        format!("ooze_spacing {:e}", meta.spacing),
        format!("ooze_rho0 {:e}", meta.rho0),
    ]
}

/// Writes `frame` as binary little-endian PLY.
pub fn write_frame<W: Write>(out: &mut W, frame: &ParticleFrame) -> io::Result<()> {
    let mut ply = Ply::<Row>::new();
    ply.header.encoding = Encoding::BinaryLittleEndian;
    ply.header.comments = meta_comments(&frame.meta);
    let mut vertex = ElementDef::new("vertex".to_string());
    for p in PROPERTIES {
        vertex.properties.add(PropertyDef::new(
            p.to_string(),
            PropertyType::Scalar(ScalarType::Float),
        ));
    }
    vertex.count = frame.len();
    ply.header.elements.add(vertex);
    let rows = (0..frame.len())
        .map(|i| {
            let (x, v) = (frame.positions[i], frame.velocities[i]);
            Row([
                x[0],
                x[1],
                x[2],
                v[0],
                v[1],
                v[2],
                frame.densities[i],
                frame.masses[i],
                frame.strain[i],
            ])
        })
        .collect();
    ply.payload.insert("vertex".to_string(), rows);
    Writer::<Row>::new().write_ply(out, &mut ply)?;
    Ok(())
}

fn parse_meta<T: std::str::FromStr>(
    comments: &[String],
    key: &'static str,
    path: &Path,
) -> Result<T, FrameError> {
    let prefix = format!("ooze_{key} ");
    let value = comments
        .iter()
        .find_map(|c| c.strip_prefix(&prefix))
        .map(str::trim);
    value
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| FrameError::BadMeta {
            path: path.to_path_buf(),
            key,
            value: value.unwrap_or("").to_string(),
        })
}

/// Reads a frame written by [`write_frame`]; `path` names the source in errors.
pub fn read_frame<R: BufRead>(source: R, path: &Path) -> Result<ParticleFrame, FrameError> {
    let ply_err = |e: &dyn std::fmt::Display| FrameError::Ply {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut reader = Reader::new(source);
    let parser = Parser::<Row>::new();
    let header = parser.read_header(&mut reader).map_err(|e| ply_err(&e))?;
    let vertex = header
        .elements
        .get("vertex")
        .ok_or(FrameError::NoVertexElement {
            path: path.to_path_buf(),
        })?;
    for property in PROPERTIES {
        match vertex.properties.get(property).map(|p| &p.data_type) {
            Some(PropertyType::Scalar(ScalarType::Float)) => {}
            _ => {
                return Err(FrameError::MissingProperty {
                    path: path.to_path_buf(),
                    property,
                })
            }
        }
    }
    let c = &header.comments;
    let kernel_name: String = parse_meta(c, "kernel", path)?;
    let meta = FrameMeta {
        frame: parse_meta(c, "frame", path)?,
        time: parse_meta(c, "time", path)?,
        kernel: KernelKind::from_name(&kernel_name).ok_or_else(|| FrameError::BadMeta {
            path: path.to_path_buf(),
            key: "kernel",
            value: kernel_name.clone(),
        })?,
        h: parse_meta(c, "h", path)?,
        spacing: parse_meta(c, "spacing", path)?,
        rho0: parse_meta(c, "rho0", path)?,
    };
    if let Some((first, _)) = header
        .elements
        .first()
        .filter(|(name, _)| *name != "vertex")
    {
        return Err(FrameError::VertexNotFirst {
            path: path.to_path_buf(),
            first: first.clone(),
        });
    }
    let expected = vertex.count;
    // The payload, whole: its length says how many particles it can hold before the
    // parser allocates for the header's count (which may be anything).
    let mut payload = Vec::new();
    reader
        .get_mut()
        .read_to_end(&mut payload)
        .map_err(|source| FrameError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    let ascii = header.encoding == Encoding::Ascii;
    let row_min: usize = vertex
        .properties
        .values()
        .map(|p| match (&p.data_type, ascii) {
            (_, true) => 2, // at least one digit and a separator
            (PropertyType::Scalar(s), false) => scalar_bytes(s),
            (PropertyType::List(count, _), false) => scalar_bytes(count),
        })
        .sum::<usize>()
        .max(1);
    if (expected as u128) * (row_min as u128) > payload.len() as u128 {
        let found = if ascii {
            payload
                .split(|&b| b == b'\n')
                .filter(|l| l.iter().any(|b| !b.is_ascii_whitespace()))
                .count()
        } else {
            payload.len() / row_min
        };
        return Err(FrameError::Truncated {
            path: path.to_path_buf(),
            expected,
            found,
        });
    }
    let rows = parser
        .read_payload_for_element(&mut Reader::new(&payload[..]), vertex, &header)
        .map_err(|e| FrameError::BadPayload {
            path: path.to_path_buf(),
            expected,
            message: e.to_string(),
        })?;
    if rows.len() != expected {
        return Err(FrameError::Truncated {
            path: path.to_path_buf(),
            expected,
            found: rows.len(),
        });
    }
    let mut frame = ParticleFrame {
        meta,
        positions: Vec::with_capacity(expected),
        velocities: Vec::with_capacity(expected),
        densities: Vec::with_capacity(expected),
        masses: Vec::with_capacity(expected),
        strain: Vec::with_capacity(expected),
    };
    for (index, Row(r)) in rows.into_iter().enumerate() {
        if let Some(k) = r.iter().position(|v| !v.is_finite()) {
            return Err(FrameError::NonFinite {
                path: path.to_path_buf(),
                index,
                property: PROPERTIES[k],
            });
        }
        frame.positions.push([r[0], r[1], r[2]]);
        frame.velocities.push([r[3], r[4], r[5]]);
        frame.densities.push(r[6]);
        frame.masses.push(r[7]);
        frame.strain.push(r[8]);
    }
    Ok(frame)
}

/// Bytes of one binary PLY scalar.
fn scalar_bytes(s: &ScalarType) -> usize {
    match s {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    }
}

/// Reads the frame at `path`.
pub fn read_frame_file(path: &Path) -> Result<ParticleFrame, FrameError> {
    let file = std::fs::File::open(path).map_err(|source| FrameError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_frame(BufReader::new(file), path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(n: usize) -> ParticleFrame {
        let f = |i: usize, k: usize| (i * 7 + k) as f32 * 0.125 - 3.0;
        ParticleFrame {
            meta: FrameMeta {
                frame: 12,
                time: 0.48,
                kernel: KernelKind::WendlandC2,
                h: 0.15,
                spacing: 0.117,
                rho0: 1.0,
            },
            positions: (0..n).map(|i| [f(i, 0), f(i, 1), f(i, 2)]).collect(),
            velocities: (0..n).map(|i| [f(i, 3), f(i, 4), f(i, 5)]).collect(),
            densities: (0..n).map(|i| f(i, 6)).collect(),
            masses: (0..n).map(|i| f(i, 7)).collect(),
            strain: (0..n).map(|i| f(i, 8)).collect(),
        }
    }

    #[test]
    fn round_trip_is_exact_and_binary() {
        let frame = sample(1000);
        let mut buf = Vec::new();
        write_frame(&mut buf, &frame).unwrap();
        let text = String::from_utf8_lossy(&buf[..300]);
        assert!(text.contains("format binary_little_endian 1.0"));
        assert!(text.contains("element vertex 1000"));
        // Header plus 9 little-endian floats per particle, nothing else.
        let header_len = buf.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        assert_eq!(buf.len() - header_len, 1000 * 9 * 4);
        let x0 = f32::from_le_bytes(buf[header_len..header_len + 4].try_into().unwrap());
        assert_eq!(x0, frame.positions[0][0]);
        let back = read_frame(&buf[..], Path::new("mem.ply")).unwrap();
        assert_eq!(back, frame);
    }

    #[test]
    fn truncated_frame_is_an_error_naming_the_file() {
        let mut buf = Vec::new();
        write_frame(&mut buf, &sample(10)).unwrap();
        buf.truncate(buf.len() - 5);
        let err = read_frame(&buf[..], Path::new("cut.ply")).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("cut.ply") && msg.contains("truncated"),
            "{msg}"
        );
        // Issue 15: it said "file holds 0" whatever it held. 10 particles less 5 bytes
        // hold 9 whole ones.
        assert!(
            msg.contains("header promises 10 particles, file holds 9"),
            "{msg}"
        );
        // A count far beyond the payload is refused before anything is allocated for it.
        let mut big = Vec::new();
        write_frame(&mut big, &sample(3)).unwrap();
        let text = String::from_utf8_lossy(&big).replacen(
            "element vertex 3",
            "element vertex 4000000000",
            1,
        );
        let mut bytes = text.into_bytes();
        let header_end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        bytes.truncate(header_end);
        bytes.extend_from_slice(&big[big.len() - 3 * 36..]);
        let msg = read_frame(&bytes[..], Path::new("big.ply"))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("big.ply: truncated: header promises 4000000000 particles, file holds 3"),
            "{msg}"
        );
    }

    #[test]
    fn an_element_before_vertex_is_refused_by_name() {
        let text = "ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nelement vertex 1\nproperty float x\nend_header\n";
        // The properties are checked first; with all of them the order is named.
        let full = text.replace(
            "property float x\n",
            &PROPERTIES.map(|p| format!("property float {p}\n")).concat(),
        );
        let full = full.replace(
            "end_header\n",
            "comment ooze_frame 0\ncomment ooze_time 0\ncomment ooze_kernel cubic_spline\ncomment ooze_h 1\ncomment ooze_spacing 1\ncomment ooze_rho0 1\nend_header\n1 2 3 4 5 6 7 8 9\n",
        );
        let err = read_frame(full.as_bytes(), Path::new("order.ply")).unwrap_err();
        assert!(
            err.to_string()
                .contains("element `face` comes before `vertex`"),
            "{err}"
        );
    }

    #[test]
    fn missing_property_is_named() {
        let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n";
        let err = read_frame(text.as_bytes(), Path::new("bare.ply")).unwrap_err();
        assert!(err.to_string().contains("`y`"), "{err}");
    }
}
