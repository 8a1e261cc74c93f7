//! `ooze compare A B`: distances and measures of two closed surfaces.
//!
//! Each of A and B is a mesh file (`.ply` or `.stl`) or a run directory together with a frame
//! number (`--frame`, and `--frame-b` for B when it differs), which picks
//! `DIR/meshes/frame_NNNN.ply` (or `.stl` when there is no PLY).

use anyhow::{bail, Context};
use clap::Args;
use ooze_mesh::compare::{CompareError, Comparison, SurfaceStats};
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// First surface: a .ply/.stl mesh, or a run directory (with --frame).
    pub a: PathBuf,
    /// Second surface: a .ply/.stl mesh, or a run directory (with --frame or --frame-b).
    pub b: PathBuf,
    /// Frame to take from run directories.
    #[arg(long)]
    pub frame: Option<u32>,
    /// Frame to take from B when it is a run directory (default: --frame).
    #[arg(long)]
    pub frame_b: Option<u32>,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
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
    let meshes = if arg.join("meshes").is_dir() {
        arg.join("meshes")
    } else {
        arg.to_path_buf()
    };
    for ext in ["ply", "stl"] {
        let p = meshes.join(super::mesh::frame_file_name(n, ext));
        if p.is_file() {
            return Ok(p);
        }
    }
    bail!(
        "{}: no mesh for frame {n} (frame_{n:04}.ply or .stl); run `ooze mesh` first",
        meshes.display()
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

/// The text report.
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

/// `ooze compare`.
pub fn run(args: &CompareArgs) -> anyhow::Result<Comparison> {
    let a = resolve(&args.a, args.frame)?;
    let b = resolve(&args.b, args.frame_b.or(args.frame))?;
    let c = compare_files(&a, &b)?;
    if args.json {
        let out = serde_json::json!({ "a_path": a, "b_path": b, "comparison": &c });
        println!(
            "{}",
            serde_json::to_string_pretty(&out).context("cannot format JSON")?
        );
    } else {
        print!("{}", report(&a, &b, &c));
    }
    Ok(c)
}
