//! `ooze render` and `ooze figure` end to end, with the real POV-Ray.
//! Set OOZE_SKIP_POVRAY=1 to skip where POV-Ray cannot be installed (refused under CI=true:
//! there a missing POV-Ray fails the run).

use ooze_pipeline::render_run;
use ooze_pipeline::{NoProgress, RunDir};
use ooze_pov::RenderSettings;
use ooze_pov::{uv_sphere, Mesh};
use std::path::{Path, PathBuf};
use std::process::Command;

struct Dir(PathBuf);
impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn skip() -> bool {
    if std::env::var_os("OOZE_SKIP_POVRAY").is_some() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "OOZE_SKIP_POVRAY is refused under CI=true: POV-Ray must be installed (scripts/setup.sh)"
        );
        eprintln!("OOZE_SKIP_POVRAY set: skipping");
        return true;
    }
    assert!(
        ooze_pov::povray_available(),
        "povray is not installed: run scripts/setup.sh, or set OOZE_SKIP_POVRAY=1"
    );
    false
}

/// Binary little-endian PLY as ooze's mesher writes it.
fn write_ply(path: &Path, m: &Mesh) {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\n\
         property float y\nproperty float z\nproperty float nx\nproperty float ny\n\
         property float nz\nelement face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        m.vertices.len(),
        m.triangles.len()
    )
    .into_bytes();
    for (v, n) in m.vertices.iter().zip(&m.normals) {
        for c in v.iter().chain(n) {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    for t in &m.triangles {
        b.push(3);
        for i in t {
            b.extend_from_slice(&i.to_le_bytes());
        }
    }
    std::fs::write(path, b).unwrap();
}

/// A fake run: a sphere falling and squashing over frames 0..=4 (frame 3 has no surface).
fn run_dir(name: &str, mu: f64, k: f64) -> Dir {
    let dir = std::env::temp_dir().join(format!("ooze-render-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("meshes")).unwrap();
    for f in 0..5u32 {
        let mut m = uv_sphere([0.0, 2.0 - 0.3 * f as f32, 0.0], 1.0, 10, 20);
        for v in &mut m.vertices {
            v[1] *= 1.0 - 0.1 * f as f32;
        }
        if f == 3 {
            m = Mesh::default();
        }
        if f == 1 {
            // A sliver as marching cubes makes them: zero area once rounded to 0.1 mm.
            let p = m.vertices[5];
            let base = m.vertices.len() as u32;
            m.vertices
                .extend([[p[0] + 1e-5, p[1], p[2]], [p[0], p[1] + 2e-5, p[2]]]);
            m.normals.extend([[0.0, 1.0, 0.0]; 2]);
            m.triangles.push([5, base, base + 1]);
        }
        write_ply(&dir.join(format!("meshes/frame_{f:04}.ply")), &m);
    }
    let json = serde_json::json!({
        "scene": {
            "name": name,
            "material": { "mu": mu, "k": k, "nu": 1.0 },
            "render": { "width": 64, "height": 48, "camera": "sphere_drop", "gif_width": 32 }
        }
    });
    std::fs::write(dir.join("run.json"), json.to_string()).unwrap();
    Dir(dir)
}

fn dims(p: &Path) -> (u32, u32) {
    image::image_dimensions(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn ooze(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_ooze"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn render_run_writes_scenes_frames_sheet_and_gif() {
    if skip() {
        return;
    }
    let run = run_dir("sphere_drop_a", 10.0, 1.0);
    let s = RunDir::new(&run.0).render_settings().unwrap();
    assert_eq!((s.width, s.height), (64, 48));
    let sum = render_run(&run.0, &s, None, &NoProgress).unwrap();
    assert_eq!(sum.rendered, vec![0, 1, 2, 3, 4]);
    assert_eq!(sum.empty_frames, vec![3]);
    assert!(sum
        .warnings
        .iter()
        .any(|w| w.contains("frame 3") && w.contains("no surface")));
    assert!(
        sum.warnings
            .iter()
            .any(|w| w.starts_with("left out 1 triangles that have zero area")),
        "{:?}",
        sum.warnings
    );
    for f in 0..5 {
        assert!(run.0.join(format!("pov/frame_{f:04}.inc")).is_file());
        assert_eq!(
            dims(&run.0.join(format!("frames/frame_{f:04}.png"))),
            (64, 48)
        );
    }
    let ini = std::fs::read_to_string(run.0.join("pov/scene.ini")).unwrap();
    assert!(ini.contains("Initial_Frame=0\nFinal_Frame=4\n"), "{ini}");
    let (w, h) = dims(&run.0.join("sheet.png"));
    assert!(w > 3 * 64 && h > 48, "sheet {w}x{h}");
    use image::AnimationDecoder;
    let gif = std::fs::File::open(run.0.join("animation.gif")).unwrap();
    let frames = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(gif))
        .unwrap()
        .into_frames()
        .collect_frames()
        .unwrap();
    assert_eq!(frames.len(), 5);
    assert_eq!(frames[0].buffer().dimensions(), (32, 24));
    // No temporary files are left behind.
    for sub in ["pov", "frames", "."] {
        for e in std::fs::read_dir(run.0.join(sub)).unwrap() {
            let name = e.unwrap().file_name().to_string_lossy().into_owned();
            assert!(!name.starts_with('.'), "{sub}/{name} left behind");
        }
    }
    // Each frame's picture differs from the next (the sphere moves).
    let a = std::fs::read(run.0.join("frames/frame_0000.png")).unwrap();
    let b = std::fs::read(run.0.join("frames/frame_0002.png")).unwrap();
    assert_ne!(a, b);
}

#[test]
fn ooze_render_flags_override_run_json_and_select_frames() {
    if skip() {
        return;
    }
    let run = run_dir("flags", 100.0, 1.0);
    let dir = run.0.to_str().unwrap();
    let out = ooze(&[
        "render", dir, "--width", "80", "--height", "40", "--frames", "1..2", "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(dims(&run.0.join("frames/frame_0001.png")), (80, 40));
    assert_eq!(dims(&run.0.join("frames/frame_0002.png")), (80, 40));
    assert!(!run.0.join("frames/frame_0000.png").exists());
    assert!(!run.0.join("pov/frame_0000.inc").exists());
    // The ini still covers the whole animation, so frames can be split across runs.
    let ini = std::fs::read_to_string(run.0.join("pov/scene.ini")).unwrap();
    assert!(
        ini.contains("Final_Frame=4") && ini.contains("Width=80"),
        "{ini}"
    );

    let out = ooze(&["render", dir, "--frames", "7..9"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no mesh frame in 7..=9") && err.contains("0..=4"),
        "{err}"
    );

    let out = ooze(&["render", dir, "--width", "0"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("render.width = 0: must be at least 16"));
}

#[test]
fn broken_mesh_is_named_and_leaves_no_half_written_scene() {
    if skip() {
        return;
    }
    let run = run_dir("broken", 10.0, 1.0);
    let bad = run.0.join("meshes/frame_0002.ply");
    let bytes = std::fs::read(&bad).unwrap();
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
    let out = ooze(&[
        "render",
        run.0.to_str().unwrap(),
        "--camera",
        "bunny",
        "--quiet",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("frame_0002.ply") && err.contains("truncated"),
        "{err}"
    );
    assert!(!run.0.join("pov/frame_0002.inc").exists());
    assert!(
        !run.0.join("frames").exists(),
        "nothing rendered before every scene was written"
    );

    let bad_json = run_dir("badjson", 10.0, 1.0);
    std::fs::write(
        bad_json.0.join("run.json"),
        r#"{"scene": {"render": {"widht": 3}}}"#,
    )
    .unwrap();
    let out = ooze(&["render", bad_json.0.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("run.json") && err.contains("widht"),
        "{err}"
    );
}

#[test]
fn missing_povray_says_how_to_install_it() {
    let run = run_dir("nopov", 10.0, 1.0);
    let out = Command::new(env!("CARGO_BIN_EXE_ooze"))
        .args(["render", run.0.to_str().unwrap()])
        .env("PATH", "/nonexistent")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("povray is not installed") && err.contains("apt-get install povray"),
        "{err}"
    );
    assert!(!run.0.join("pov").exists() && !run.0.join("frames").exists());
    // --scene-only needs no POV-Ray.
    let out = Command::new(env!("CARGO_BIN_EXE_ooze"))
        .args(["render", run.0.to_str().unwrap(), "--scene-only", "--quiet"])
        .env("PATH", "/nonexistent")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(run.0.join("pov/scene.pov").is_file() && run.0.join("pov/frame_0004.inc").is_file());
}

#[test]
fn figure_lays_runs_out_as_labelled_rows() {
    if skip() {
        return;
    }
    let a = run_dir("fig_a", 10.0, 1.0);
    let b = run_dir("fig_b", 100.0, 0.2);
    for r in [&a, &b] {
        let s = RenderSettings {
            gif: false,
            ..RunDir::new(&r.0).render_settings().unwrap()
        };
        render_run(&r.0, &s, None, &NoProgress).unwrap();
    }
    assert_eq!(
        ooze_pipeline::run_label(&b.0).unwrap(),
        vec![
            "fig_b".to_string(),
            "\u{3bc} = 100, k = 0.2, \u{3bd} = 1".to_string()
        ]
    );
    let out = a.0.join("figure.png");
    let o = ooze(&[
        "figure",
        a.0.to_str().unwrap(),
        b.0.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (w, h) = dims(&out);
    assert!(
        w > 3 * 64 && h > 2 * 48 && h < 2 * 48 + 120,
        "figure {w}x{h}"
    );

    // A run that was never rendered: a clear error, and no output file.
    let c = run_dir("fig_c", 10.0, 1.0);
    let out2 = c.0.join("f.png");
    let o = ooze(&[
        "figure",
        c.0.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("fig_c") && err.contains("ooze render"),
        "{err}"
    );
    assert!(!out2.exists());
    let o = ooze(&["figure", a.0.to_str().unwrap(), "--out", "x.jpg"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("PNG"));
}
