//! Particle files of any tool, by extension: PLY (`x y z` of any numeric type, any other
//! vertex properties, elements in any order), legacy VTK (`.vtk`), VTK XML (`.vtu`, `.vtp`)
//! and splashsurf's binary XYZ (`.xyz`: packed little-endian `f32` triples, nothing else).
//! The result is a [`PointSet`]: positions, the named point arrays found, and ooze's header
//! values when the file was written by ooze.

use crate::frame::{meta_from_comments, FrameError};
pub(crate) use crate::vtk::PointSet;
use std::path::Path;

/// The particle file formats `ooze mesh` reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PointFormat {
    Ply,
    LegacyVtk,
    Vtu,
    Xyz,
}

impl PointFormat {
    /// By extension (case-insensitive).
    pub fn of(path: &Path) -> Option<PointFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "ply" => PointFormat::Ply,
            "vtk" => PointFormat::LegacyVtk,
            "vtu" | "vtp" => PointFormat::Vtu,
            "xyz" => PointFormat::Xyz,
            _ => return None,
        })
    }
}

/// Reads the particle file at `path` (format by extension).
pub fn read_points_file(path: &Path) -> Result<PointSet, FrameError> {
    let format = PointFormat::of(path).ok_or_else(|| FrameError::Ply {
        path: path.to_path_buf(),
        message: "unknown particle file format (expected .ply, .vtk, .vtu, .vtp or .xyz)".into(),
    })?;
    let bytes = std::fs::read(path).map_err(|source| FrameError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let set = read_points(&bytes, path, format)?;
    for (index, p) in set.positions.iter().enumerate() {
        if !p.iter().all(|c| c.is_finite()) {
            return Err(FrameError::NonFinite {
                path: path.to_path_buf(),
                index,
                property: "position",
            });
        }
    }
    Ok(set)
}

/// Reads particles from `bytes` in `format`; `path` names the source in errors.
pub fn read_points(bytes: &[u8], path: &Path, format: PointFormat) -> Result<PointSet, FrameError> {
    match format {
        PointFormat::Ply => read_ply_points(bytes, path),
        PointFormat::LegacyVtk => crate::vtk::read_legacy_vtk(bytes, path),
        PointFormat::Vtu => crate::vtk::read_vtu(bytes, path),
        PointFormat::Xyz => read_xyz(bytes, path),
    }
}

/// splashsurf's `.xyz`: packed little-endian f32 triples.
pub(crate) fn read_xyz(bytes: &[u8], path: &Path) -> Result<PointSet, FrameError> {
    if !bytes.len().is_multiple_of(12) {
        return Err(FrameError::Ply {
            path: path.to_path_buf(),
            message: format!(
                "{} bytes is not a whole number of x y z float triples (12 bytes each)",
                bytes.len()
            ),
        });
    }
    let f = |b: &[u8]| f32::from_le_bytes(b.try_into().expect("4 bytes"));
    Ok(PointSet {
        positions: bytes
            .chunks_exact(12)
            .map(|c| [f(&c[0..4]), f(&c[4..8]), f(&c[8..12])])
            .collect(),
        ..Default::default()
    })
}

/// Writes positions as splashsurf's `.xyz`.
pub fn write_xyz<W: std::io::Write>(out: &mut W, positions: &[[f32; 3]]) -> std::io::Result<()> {
    let bytes: Vec<u8> = positions
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    out.write_all(&bytes)
}

fn read_ply_points(bytes: &[u8], path: &Path) -> Result<PointSet, FrameError> {
    let (header, _) = crate::ply::parse_header(bytes, path).map_err(|e| FrameError::Ply {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let vertex = header
        .element("vertex")
        .ok_or(FrameError::NoVertexElement {
            path: path.to_path_buf(),
        })?;
    for property in ["x", "y", "z"] {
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
    let scalars: Vec<&str> = vertex
        .properties
        .iter()
        .filter(|p| matches!(p.kind, crate::ply::PropertyKind::Scalar(_)))
        .map(|p| p.name.as_str())
        .collect();
    let (_, mut cols) =
        crate::ply::read_columns(bytes, path, &[("vertex", &scalars)]).map_err(|e| match e {
            crate::ply::PlyError::Truncated { expected, .. } => FrameError::Truncated {
                path: path.to_path_buf(),
                expected,
                found: 0,
            },
            other => FrameError::Ply {
                path: path.to_path_buf(),
                message: other.to_string(),
            },
        })?;
    let meta = meta_from_comments(&header.comments, path)?;
    let x = cols.take_scalar("vertex", "x").unwrap_or_default();
    let y = cols.take_scalar("vertex", "y").unwrap_or_default();
    let z = cols.take_scalar("vertex", "z").unwrap_or_default();
    let positions = (0..x.len())
        .map(|i| [x[i] as f32, y[i] as f32, z[i] as f32])
        .collect();
    let mut arrays = Vec::new();
    // vx vy vz (ooze, SPlisHSPlasH) become one `velocity` vector.
    if let (Some(vx), Some(vy), Some(vz)) = (
        cols.take_scalar("vertex", "vx"),
        cols.take_scalar("vertex", "vy"),
        cols.take_scalar("vertex", "vz"),
    ) {
        let v = (0..vx.len())
            .flat_map(|i| [vx[i] as f32, vy[i] as f32, vz[i] as f32])
            .collect();
        arrays.push(("velocity".to_string(), 3, v));
    }
    for name in scalars {
        if let Some(v) = cols.take_scalar("vertex", name) {
            arrays.push((
                name.to_string(),
                1,
                v.into_iter().map(|x| x as f32).collect(),
            ));
        }
    }
    Ok(PointSet {
        positions,
        arrays,
        time: meta.as_ref().map(|m| m.time),
        meta,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xyz_round_trips_and_odd_sizes_are_refused() {
        let p = vec![[1.0f32, 2.0, 3.0], [-4.0, 5.5, 6.25]];
        let mut buf = Vec::new();
        write_xyz(&mut buf, &p).unwrap();
        assert_eq!(buf.len(), 24);
        assert_eq!(read_xyz(&buf, Path::new("a.xyz")).unwrap().positions, p);
        let e = read_xyz(&buf[..23], Path::new("b.xyz"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("b.xyz") && e.contains("23 bytes"), "{e}");
    }

    #[test]
    fn foreign_ply_with_double_int_and_extra_properties() {
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement camera 1\nproperty float fov\nelement vertex 2\nproperty double x\nproperty int y\nproperty uchar z\nproperty float density\nproperty list uchar int neighbours\nend_header\n".to_vec();
        b.extend(1.0f32.to_le_bytes());
        for (x, y, z, d) in [(0.5f64, -3i32, 7u8, 1000.0f32), (1.5, 4, 255, 999.0)] {
            b.extend(x.to_le_bytes());
            b.extend(y.to_le_bytes());
            b.push(z);
            b.extend(d.to_le_bytes());
            b.extend([1u8, 0, 0, 0, 0]);
        }
        let s = read_points(&b, Path::new("f.ply"), PointFormat::Ply).unwrap();
        assert_eq!(s.positions, vec![[0.5, -3.0, 7.0], [1.5, 4.0, 255.0]]);
        assert_eq!(s.array("density", 1).unwrap(), &[1000.0, 999.0]);
        assert!(s.meta.is_none());
    }
}
