//! Writes a POV-Ray scene of a UV sphere with about N triangles, for timing POV-Ray's
//! parser (see scripts/pov_parse_time.sh).
//!
//! cargo run --release -p ooze-pov --example parse_scene -- N OUT_DIR [compact|verbose]
//!
//! `compact` (default) is what ooze writes; `verbose` writes every float with Rust's
//! shortest round-trip formatting and spaces, for comparison.

use ooze_pov::uv_sphere;
use ooze_pov::{
    write_frame_inc, write_scene_ini, write_scene_pov, Camera, CameraPreset, MeshRef,
    RenderSettings,
};
use std::io::Write;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: parse_scene N_TRIANGLES OUT_DIR [compact|verbose]";
    let n: u64 = args.get(1).ok_or(usage)?.parse()?;
    let out = std::path::PathBuf::from(args.get(2).ok_or(usage)?);
    let verbose = match args.get(3).map(String::as_str) {
        None | Some("compact") => false,
        Some("verbose") => true,
        Some(other) => return Err(format!("unknown style `{other}`; {usage}").into()),
    };
    // 2 lon (lat - 1) triangles with lon = 2 (lat - 1).
    let lat = ((n as f64 / 4.0).sqrt().round() as u32).max(2) + 1;
    let lon = ((n as f64 / (2.0 * (lat - 1) as f64)).round() as u32).max(3);
    let mesh = uv_sphere([0.0, 1.5, 0.0], 1.0, lat, lon);
    std::fs::create_dir_all(out.join("pov"))?;
    std::fs::create_dir_all(out.join("frames"))?;
    let s = RenderSettings {
        width: 16,
        height: 12,
        antialias: false,
        ..RenderSettings::default()
    };
    let inc_path = out.join("pov/frame_0000.inc");
    ooze_io::write_atomic(&inc_path, |w| {
        if verbose {
            writeln!(
                w,
                "#declare Fluid_Present = true;\n#declare Fluid = mesh2 {{"
            )?;
            writeln!(w, "  vertex_vectors {{ {},", mesh.vertices.len())?;
            for v in &mesh.vertices {
                writeln!(w, "    <{:?}, {:?}, {:?}>,", v[0], v[1], -v[2])?;
            }
            writeln!(w, "  }}\n  normal_vectors {{ {},", mesh.normals.len())?;
            for v in &mesh.normals {
                writeln!(w, "    <{:?}, {:?}, {:?}>,", v[0], v[1], -v[2])?;
            }
            writeln!(w, "  }}\n  face_indices {{ {},", mesh.triangles.len())?;
            for t in &mesh.triangles {
                writeln!(w, "    <{}, {}, {}>,", t[0], t[2], t[1])?;
            }
            writeln!(w, "  }}\n}}")
        } else {
            write_frame_inc(w, 0, &MeshRef::from(&mesh), s.decimals)
                .map(|_| ())
                .map_err(std::io::Error::other)
        }
    })?;
    let camera = Camera::from_preset(CameraPreset::SphereDrop, None, 4.0 / 3.0);
    ooze_io::write_atomic(&out.join("pov/scene.pov"), |w| {
        write_scene_pov(w, &s, &camera).map_err(std::io::Error::other)
    })?;
    ooze_io::write_atomic(&out.join("pov/scene.ini"), |w| {
        write_scene_ini(w, &s, 0, 0).map_err(std::io::Error::other)
    })?;
    let bytes = std::fs::metadata(&inc_path)?.len();
    println!(
        "{} triangles, {} vertices, {} bytes",
        mesh.triangles.len(),
        mesh.vertices.len(),
        bytes
    );
    Ok(())
}
