//! Particle frames: binary little-endian PLY, one `vertex` element per particle.
//!
//! Properties, all `float`: `x y z` (m), `vx vy vz` (m/s), `density` (kg/m^3),
//! `mass` (kg), `strain` (Frobenius norm of the elastic strain epsE, dimensionless; 0 when
//! the scene has no elasticity), `pressure` (Pa), `plastic_rate` (Frobenius norm of the
//! plastic rate R, 1/s; 0 without plasticity). The header carries what a reader needs to rebuild the
//! colour field with the simulation's own kernel, as `comment ooze_KEY VALUE` lines:
//! `ooze_frame`, `ooze_time` (s), `ooze_kernel` (`cubic_spline` | `wendland_c2`),
//! `ooze_h` (smoothing length, m), `ooze_spacing` (initial particle spacing, m),
//! `ooze_rho0` (kg/m^3). splashsurf and ParaView read the file as a point cloud.

use ooze_sim::kernel::KernelKind;
use std::io::{self, BufRead, Write};
use std::path::{Path, PathBuf};

/// The per-vertex properties of a frame, in file order.
pub(crate) const PROPERTIES: [&str; 11] = [
    "x",
    "y",
    "z",
    "vx",
    "vy",
    "vz",
    "density",
    "mass",
    "strain",
    "pressure",
    "plastic_rate",
];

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
    /// Pressure p = k (rho - rho0) (Pa).
    pub pressure: Vec<f32>,
    /// Frobenius norm of the plastic rate R (eq. 11, 1/s); 0 without plasticity.
    pub plastic_rate: Vec<f32>,
}

impl ParticleFrame {
    /// A frame of particles at rest at `positions`: each of mass `mass` (kg) and density
    /// `density` (kg/m^3), no velocity, strain, pressure or plastic rate.
    pub fn at_rest(
        meta: FrameMeta,
        positions: Vec<[f32; 3]>,
        mass: f32,
        density: f32,
    ) -> ParticleFrame {
        let n = positions.len();
        ParticleFrame {
            meta,
            positions,
            velocities: vec![[0.0; 3]; n],
            densities: vec![density; n],
            masses: vec![mass; n],
            strain: vec![0.0; n],
            pressure: vec![0.0; n],
            plastic_rate: vec![0.0; n],
        }
    }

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
    #[error("{path}: vertex property `{property}` is missing or not a scalar")]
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
    #[error("{path}: particle {index} has a non-finite {property}")]
    NonFinite {
        path: PathBuf,
        index: usize,
        property: &'static str,
    },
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

/// The value of property `k` (index into [`PROPERTIES`]) of particle `i`.
#[inline]
pub(crate) fn property_value(frame: &ParticleFrame, k: usize, i: usize) -> f32 {
    match k {
        0..=2 => frame.positions[i][k],
        3..=5 => frame.velocities[i][k - 3],
        6 => frame.densities[i],
        7 => frame.masses[i],
        8 => frame.strain[i],
        9 => frame.pressure[i],
        _ => frame.plastic_rate[i],
    }
}

/// Checks that every per-particle array has one entry per position.
pub(crate) fn check_lengths(frame: &ParticleFrame) -> io::Result<()> {
    let n = frame.len();
    let lens = [
        ("velocities", frame.velocities.len()),
        ("densities", frame.densities.len()),
        ("masses", frame.masses.len()),
        ("strain", frame.strain.len()),
        ("pressure", frame.pressure.len()),
        ("plastic_rate", frame.plastic_rate.len()),
    ];
    match lens.iter().find(|(_, l)| *l != n) {
        Some((name, l)) => Err(io::Error::other(format!(
            "frame {}: {l} {name} for {n} particles",
            frame.meta.frame
        ))),
        None => Ok(()),
    }
}

/// Writes `frame` as binary little-endian PLY.
pub fn write_frame<W: Write>(out: &mut W, frame: &ParticleFrame) -> io::Result<()> {
    check_lengths(frame)?;
    let mut header = String::from("ply\nformat binary_little_endian 1.0\n");
    for c in meta_comments(&frame.meta) {
        header.push_str(&format!("comment {c}\n"));
    }
    header.push_str(&format!("element vertex {}\n", frame.len()));
    for p in PROPERTIES {
        header.push_str(&format!("property float {p}\n"));
    }
    header.push_str("end_header\n");
    out.write_all(header.as_bytes())?;
    let mut buf = Vec::with_capacity(1 << 16);
    for i in 0..frame.len() {
        for k in 0..PROPERTIES.len() {
            buf.extend_from_slice(&property_value(frame, k, i).to_le_bytes());
        }
        if buf.len() >= (1 << 16) - 64 {
            out.write_all(&buf)?;
            buf.clear();
        }
    }
    out.write_all(&buf)
}

pub(crate) fn parse_meta<T: std::str::FromStr>(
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

/// The run's header comments (`ooze_kernel`, `ooze_h`, ...) as a [`FrameMeta`]; `None`
/// when the file has no `ooze_h` comment (not written by ooze), an error when it has one
/// but a value is bad.
pub(crate) fn meta_from_comments(
    comments: &[String],
    path: &Path,
) -> Result<Option<FrameMeta>, FrameError> {
    if !comments.iter().any(|c| c.starts_with("ooze_h ")) {
        return Ok(None);
    }
    let kernel_name: String = parse_meta(comments, "kernel", path)?;
    Ok(Some(FrameMeta {
        frame: parse_meta(comments, "frame", path)?,
        time: parse_meta(comments, "time", path)?,
        kernel: KernelKind::from_name(&kernel_name).ok_or_else(|| FrameError::BadMeta {
            path: path.to_path_buf(),
            key: "kernel",
            value: kernel_name.clone(),
        })?,
        h: parse_meta(comments, "h", path)?,
        spacing: parse_meta(comments, "spacing", path)?,
        rho0: parse_meta(comments, "rho0", path)?,
    }))
}

fn from_ply_error(e: crate::ply::PlyError, path: &Path) -> FrameError {
    match e {
        crate::ply::PlyError::Truncated {
            expected, found, ..
        } => FrameError::Truncated {
            path: path.to_path_buf(),
            expected,
            found,
        },
        other => FrameError::Ply {
            path: path.to_path_buf(),
            message: other.to_string(),
        },
    }
}

/// Reads a frame written by [`write_frame`] (any numeric property type is accepted;
/// `pressure` and `plastic_rate`, absent from frames of earlier versions, read as 0);
/// `path` names the source in errors.
pub fn read_frame<R: BufRead>(mut source: R, path: &Path) -> Result<ParticleFrame, FrameError> {
    let mut bytes = Vec::new();
    source
        .read_to_end(&mut bytes)
        .map_err(|source| FrameError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    read_frame_bytes(&bytes, path)
}

/// [`read_frame`] on bytes in memory.
pub(crate) fn read_frame_bytes(bytes: &[u8], path: &Path) -> Result<ParticleFrame, FrameError> {
    let (header, _) = crate::ply::parse_header(bytes, path).map_err(|e| from_ply_error(e, path))?;
    let vertex = header
        .element("vertex")
        .ok_or(FrameError::NoVertexElement {
            path: path.to_path_buf(),
        })?;
    for property in &PROPERTIES[..9] {
        if !matches!(
            vertex.property(property).map(|p| &p.kind),
            Some(crate::ply::PropertyKind::Scalar(_))
        ) {
            return Err(FrameError::MissingProperty {
                path: path.to_path_buf(),
                property,
            });
        }
    }
    let meta = meta_from_comments(&header.comments, path)?.ok_or_else(|| FrameError::BadMeta {
        path: path.to_path_buf(),
        key: "h",
        value: String::new(),
    })?;
    let expected = vertex.count;
    let (_, mut cols) = crate::ply::read_columns(bytes, path, &[("vertex", &PROPERTIES)])
        .map_err(|e| from_ply_error(e, path))?;
    let mut column = |k: usize| -> Vec<f64> {
        cols.take_scalar("vertex", PROPERTIES[k])
            .unwrap_or_else(|| vec![0.0; expected])
    };
    let c: Vec<Vec<f64>> = (0..PROPERTIES.len()).map(&mut column).collect();
    for (k, values) in c.iter().enumerate() {
        if let Some(index) = values
            .iter()
            .position(|v| !(v.is_finite() && (*v as f32).is_finite()))
        {
            return Err(FrameError::NonFinite {
                path: path.to_path_buf(),
                index,
                property: PROPERTIES[k],
            });
        }
    }
    let f = |k: usize| c[k].iter().map(|&v| v as f32).collect::<Vec<f32>>();
    let v3 = |k: usize| {
        (0..expected)
            .map(|i| [c[k][i] as f32, c[k + 1][i] as f32, c[k + 2][i] as f32])
            .collect::<Vec<_>>()
    };
    Ok(ParticleFrame {
        meta,
        positions: v3(0),
        velocities: v3(3),
        densities: f(6),
        masses: f(7),
        strain: f(8),
        pressure: f(9),
        plastic_rate: f(10),
    })
}

/// Reads the frame at `path`.
pub fn read_frame_file(path: &Path) -> Result<ParticleFrame, FrameError> {
    let bytes = std::fs::read(path).map_err(|source| FrameError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_frame_bytes(&bytes, path)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A frame of `n` particles whose every attribute differs (shared with the VTK tests).
    pub(crate) fn sample(n: usize) -> ParticleFrame {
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
            pressure: (0..n).map(|i| f(i, 9)).collect(),
            plastic_rate: (0..n).map(|i| f(i, 10)).collect(),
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
        // Header plus 11 little-endian floats per particle, nothing else.
        let header_len = buf.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        assert_eq!(buf.len() - header_len, 1000 * 11 * 4);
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
        bytes.extend_from_slice(&big[big.len() - 3 * 4 * PROPERTIES.len()..]);
        let msg = read_frame(&bytes[..], Path::new("big.ply"))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("big.ply: truncated: header promises 4000000000 particles, file holds 3"),
            "{msg}"
        );
    }

    #[test]
    fn missing_property_is_named() {
        let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n";
        let err = read_frame(text.as_bytes(), Path::new("bare.ply")).unwrap_err();
        assert!(err.to_string().contains("`y`"), "{err}");
    }
}
