//! `ooze compare A B`: distances and measures of two closed surfaces.
//!
//! Each of A and B is a mesh file (`.ply` or `.stl`) or a run directory together with a frame
//! number (`--frame`, and `--frame-b` for B when it differs), which picks
//! `DIR/meshes/frame_NNNN.ply` (or `.stl` when there is no PLY).

use crate::run_dir::{frame_file_name, RunDir};
use anyhow::bail;
use ooze_mesh::{CompareError, Comparison, SurfaceStats};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Two surfaces compared, and the files they were read from.
#[derive(Clone, Debug, Serialize)]
pub struct Compared {
    pub a_path: PathBuf,
    pub b_path: PathBuf,
    pub comparison: Comparison,
}

/// `ooze compare A B`: each of `a`, `b` a mesh file or a run directory (then the mesh of
/// `frame`, or of `frame_b` for B where given).
pub fn compare(
    a: &Path,
    b: &Path,
    frame: Option<u32>,
    frame_b: Option<u32>,
) -> anyhow::Result<Compared> {
    let a_path = resolve(a, frame)?;
    let b_path = resolve(b, frame_b.or(frame))?;
    let comparison = compare_files(&a_path, &b_path)?;
    Ok(Compared {
        a_path,
        b_path,
        comparison,
    })
}

/// The mesh file that `arg` names: itself, or a frame's mesh in a run directory.
pub fn resolve(arg: &Path, frame: Option<u32>) -> anyhow::Result<PathBuf> {
    if !arg.is_dir() {
        return Ok(arg.to_path_buf());
    }
    let Some(n) = frame else {
        bail!(
            "{}: is a run directory; say which frame with --frame N",
            arg.display()
        )
    };
    // A run directory, or its meshes/ folder itself.
    let run = RunDir::new(arg);
    let meshes = if run.meshes_dir().is_dir() {
        run.meshes_dir()
    } else {
        arg.to_path_buf()
    };
    for ext in ["ply", "stl"] {
        let p = meshes.join(frame_file_name(n, ext));
        if p.is_file() {
            return Ok(p);
        }
    }
    bail!(
        "{}: no mesh for frame {n} ({} or .stl); run `ooze mesh` first",
        meshes.display(),
        frame_file_name(n, "ply")
    )
}

/// Reads both meshes and compares them; errors name the file at fault.
pub fn compare_files(a: &Path, b: &Path) -> anyhow::Result<Comparison> {
    let ma = ooze_mesh::read_mesh_file(a)?;
    let mb = ooze_mesh::read_mesh_file(b)?;
    ooze_mesh::compare(&ma, &mb).map_err(|e| {
        let path = match &e {
            CompareError::Empty { which } | CompareError::NotClosed { which, .. } => {
                if *which == "A" {
                    a
                } else {
                    b
                }
            }
        };
        anyhow::anyhow!("{}: {e}", path.display())
    })
}

fn fmt3(v: [f64; 3]) -> String {
    format!("({:.6}, {:.6}, {:.6})", v[0], v[1], v[2])
}

/// The text report of `ooze compare`.
pub fn report(a: &Path, b: &Path, c: &Comparison) -> String {
    let mut s = String::new();
    let side = |s: &mut String, name: &str, path: &Path, st: &SurfaceStats| {
        s.push_str(&format!("{name}: {}\n", path.display()));
        s.push_str(&format!(
            "  vertices {}  triangles {}  components {}\n",
            st.vertices, st.triangles, st.components
        ));
        s.push_str(&format!(
            "  area {:.6e}  volume {:.6e}\n",
            st.area, st.volume
        ));
        s.push_str(&format!(
            "  bbox {} .. {}\n",
            fmt3(st.bbox_min),
            fmt3(st.bbox_max)
        ));
        s.push_str(&format!("  centroid {}\n", fmt3(st.centroid)));
    };
    side(&mut s, "A", a, &c.a);
    side(&mut s, "B", b, &c.b);
    s.push_str(&format!(
        "symmetric Hausdorff distance {:.6e}  (A->B max {:.6e}, B->A max {:.6e})\n",
        c.hausdorff, c.max_a_to_b, c.max_b_to_a
    ));
    s.push_str(&format!(
        "mean surface distance A->B {:.6e}  B->A {:.6e}\n",
        c.mean_a_to_b, c.mean_b_to_a
    ));
    s.push_str(&format!(
        "B - A: area {:+.6e}  volume {:+.6e} ({:+.3}%)  centroid {} (distance {:.6e})\n",
        c.area_difference,
        c.volume_difference,
        100.0 * c.volume_relative_difference,
        fmt3(c.centroid_difference),
        c.centroid_distance
    ));
    s.push_str(&format!(
        "       bbox min {}  bbox max {}\n",
        fmt3(c.bbox_min_difference),
        fmt3(c.bbox_max_difference)
    ));
    s
}
