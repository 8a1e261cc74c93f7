//! Renders emitted scenes with the real POV-Ray (installed by scripts/setup.sh).
//! Set OOZE_SKIP_POVRAY=1 to skip these where POV-Ray cannot be installed.

use ooze_pov::{cuboid, uv_sphere, Mesh};
use ooze_pov::{render_frame, write_frame_inc, write_scene_ini, write_scene_pov, MeshRef};
use ooze_pov::{Camera, CameraPreset, Material, RenderSettings};
use std::path::{Path, PathBuf};

struct Dir(PathBuf);
impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn povray() -> Option<PathBuf> {
    if std::env::var_os("OOZE_SKIP_POVRAY").is_some() {
        eprintln!("OOZE_SKIP_POVRAY set: skipping");
        return None;
    }
    Some(ooze_pov::povray_path().expect(
        "povray is not installed: run scripts/setup.sh (apt-get install povray), \
         or set OOZE_SKIP_POVRAY=1 to skip the POV-Ray tests",
    ))
}

/// Writes RUN/pov/{frame_0000.inc,scene.pov,scene.ini} and RUN/frames/.
fn scene(name: &str, mesh: &Mesh, s: &RenderSettings, camera: &Camera) -> Dir {
    let dir = std::env::temp_dir().join(format!("ooze-pov-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("pov")).unwrap();
    std::fs::create_dir_all(dir.join("frames")).unwrap();
    let mut inc = Vec::new();
    write_frame_inc(&mut inc, 0, &MeshRef::from(mesh), s.decimals).unwrap();
    std::fs::write(dir.join("pov/frame_0000.inc"), inc).unwrap();
    let mut pov = Vec::new();
    write_scene_pov(&mut pov, s, camera).unwrap();
    std::fs::write(dir.join("pov/scene.pov"), pov).unwrap();
    let mut ini = Vec::new();
    write_scene_ini(&mut ini, s, 0, 0).unwrap();
    std::fs::write(dir.join("pov/scene.ini"), ini).unwrap();
    Dir(dir)
}

fn small(material: Material, floor: bool) -> RenderSettings {
    RenderSettings {
        width: 64,
        height: 48,
        material,
        floor,
        ..RenderSettings::default()
    }
}

fn render(povray: &Path, dir: &Dir, s: &RenderSettings) -> image::RgbImage {
    let out = render_frame(povray, &dir.0.join("frames"), 0, s).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        out.warnings.is_empty(),
        "POV-Ray warned: {:#?}",
        out.warnings
    );
    let img = image::load_from_memory(&out.png).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (64, 48));
    img
}

fn encode(linear: f64) -> f64 {
    linear.powf(1.0 / 2.2)
}

fn chroma(p: [u8; 3]) -> [f64; 3] {
    let s = p.iter().map(|&v| v as f64).sum::<f64>().max(1.0);
    p.map(|v| v as f64 / s)
}

#[test]
fn sphere_renders_fluid_colour_at_centre_and_background_at_corners() {
    let Some(povray) = povray() else { return };
    let s = small(Material::Clay, false);
    let mesh = uv_sphere([0.0, 1.6, 0.0], 1.0, 24, 48);
    let camera = Camera::from_preset(CameraPreset::SphereDrop, None, 64.0 / 48.0);
    let dir = scene("sphere", &mesh, &s, &camera);
    let img = render(&povray, &dir, &s);
    // Independently of `render_frame`'s filter: POV-Ray's whole verbose output mentions no
    // warning except the missing per-user configuration file and its option banner.
    let mut args = ooze_pov::povray_args(&s, 0, "check.png");
    args.retain(|a| a != "-V");
    let out = std::process::Command::new(&povray)
        .args(&args)
        .current_dir(dir.0.join("frames"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let text =
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    let bad: Vec<&str> = text
        .lines()
        .filter(|l| l.to_ascii_lowercase().contains("warning"))
        .filter(|l| !l.contains("Warning Stream to console"))
        .collect();
    assert!(bad.is_empty(), "POV-Ray warned: {bad:#?}");
    let user_conf = text
        .lines()
        .filter(|l| l.contains("cannot open the user configuration file"));
    assert!(user_conf.count() <= 1);
    // POV-Ray 3.7 computes in linear light (assumed_gamma 1) and writes PNGs gamma-encoded
    // for display gamma 2.2.
    let bg = ooze_pov::BACKGROUND.map(|v| (encode(v) * 255.0).round() as i32);
    for (x, y) in [(0, 0), (63, 0), (0, 47), (63, 47)] {
        let p = img.get_pixel(x, y).0;
        for k in 0..3 {
            assert!(
                (p[k] as i32 - bg[k]).abs() <= 3,
                "corner ({x},{y}) = {p:?}, background {bg:?}"
            );
        }
    }
    // The lit clay keeps its pigment's chromaticity (white light scales all channels alike,
    // and a power-law gamma keeps ratios of scaled colours).
    let centre = img.get_pixel(32, 24).0;
    let want = chroma(
        Material::Clay
            .base_color()
            .map(|v| (encode(v) * 255.0) as u8),
    );
    let got = chroma(centre);
    for k in 0..3 {
        assert!(
            (got[k] - want[k]).abs() < 0.06,
            "centre {centre:?}: chroma {got:?}, clay {want:?}"
        );
    }
}

#[test]
fn marker_on_plus_x_appears_on_the_right_and_plus_z_nearer_the_bottom() {
    let Some(povray) = povray() else { return };
    let s = RenderSettings {
        color: Some([0.9, 0.1, 0.1]),
        ..small(Material::Clay, false)
    };
    let camera = Camera::from_preset(CameraPreset::SphereDrop, None, 64.0 / 48.0);
    // A marker cube on +x (sim), then one on +z (towards the camera).
    for (name, marker_at) in [("plus-x", [2.0f32, 1.6, 0.0]), ("plus-z", [0.0, 0.3, 2.0])] {
        let h = 0.3;
        let mesh = cuboid(
            [marker_at[0] - h, marker_at[1] - h, marker_at[2] - h],
            [marker_at[0] + h, marker_at[1] + h, marker_at[2] + h],
        );
        let dir = scene(name, &mesh, &s, &camera);
        let img = render(&povray, &dir, &s);
        // Predicted by the camera model, independent of POV-Ray.
        let (u, v) = camera
            .project(marker_at.map(f64::from), 64.0 / 48.0)
            .unwrap();
        let px = ((u + 1.0) / 2.0 * 64.0) as u32;
        let py = ((1.0 - v) / 2.0 * 48.0) as u32;
        let p = img.get_pixel(px, py).0;
        assert!(
            p[0] as u32 > 2 * p[2] as u32 && p[0] > 60,
            "{name}: marker pixel ({px},{py}) = {p:?}"
        );
        // And the mirrored place (what a missing z flip or x flip would give) is background.
        let (mx, my) = match name {
            "plus-x" => (63 - px, py),
            _ => {
                let (_, v2) = camera.project([0.0, 0.3, -2.0], 64.0 / 48.0).unwrap();
                (px, ((1.0 - v2) / 2.0 * 48.0) as u32)
            }
        };
        let q = img.get_pixel(mx, my).0;
        assert!(
            q[2] > q[0],
            "{name}: mirrored place ({mx},{my}) should not be the marker: {q:?}"
        );
        if name == "plus-x" {
            assert!(u > 0.3, "the model puts +x on the right: u = {u}");
        } else {
            assert!(
                py > 24,
                "the model puts +z (nearer) below the centre: v = {v}"
            );
        }
    }
}

#[test]
fn frame_without_surface_renders_with_floor_only() {
    let Some(povray) = povray() else { return };
    let s = small(Material::Jelly, true);
    let camera = Camera::from_preset(CameraPreset::SphereDrop, None, 64.0 / 48.0);
    let dir = scene("empty", &Mesh::default(), &s, &camera);
    let inc = std::fs::read_to_string(dir.0.join("pov/frame_0000.inc")).unwrap();
    assert!(
        inc.contains("Fluid_Present = false") && !inc.contains("mesh2"),
        "{inc}"
    );
    let img = render(&povray, &dir, &s);
    // Top corners: sky; bottom centre: the grey floor (r, g, b nearly equal).
    let p = img.get_pixel(32, 46).0;
    assert!(
        (p[0] as i32 - p[2] as i32).abs() < 20 && p[0] > 60,
        "floor pixel {p:?}"
    );
}

#[test]
fn every_material_renders_without_warnings() {
    let Some(povray) = povray() else { return };
    let mesh = uv_sphere([0.0, 1.0, 0.0], 1.0, 16, 32);
    let camera = Camera::from_preset(CameraPreset::Bunny, None, 64.0 / 48.0);
    for m in Material::ALL {
        let s = small(m, true);
        let dir = scene(&format!("mat-{m}"), &mesh, &s, &camera);
        render(&povray, &dir, &s);
    }
}

#[test]
fn povray_failure_reports_its_own_error_and_the_frame() {
    let Some(povray) = povray() else { return };
    let s = small(Material::Clay, false);
    let camera = Camera::from_preset(CameraPreset::SphereDrop, None, 64.0 / 48.0);
    let dir = scene("broken", &uv_sphere([0.0; 3], 1.0, 4, 8), &s, &camera);
    std::fs::write(
        dir.0.join("pov/frame_0000.inc"),
        "#declare Fluid_Present = true;\n#declare Fluid = mesh2 { oops }\n",
    )
    .unwrap();
    let e = render_frame(&povray, &dir.0.join("frames"), 0, &s)
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame 0"), "{e}");
    assert!(
        e.contains("frame_0000.inc"),
        "POV-Ray's own text names the file: {e}"
    );
    let left: Vec<_> = std::fs::read_dir(dir.0.join("frames")).unwrap().collect();
    assert!(left.is_empty(), "no half-written image is left behind");
}

#[test]
fn povray_warnings_are_caught() {
    // Guards the "no parse warning" checks above: a scene that warns must be reported.
    let Some(povray) = povray() else { return };
    let s = small(Material::Clay, false);
    let camera = Camera::from_preset(CameraPreset::SphereDrop, None, 64.0 / 48.0);
    let dir = scene("warns", &uv_sphere([0.0; 3], 1.0, 4, 8), &s, &camera);
    let inc = dir.0.join("pov/frame_0000.inc");
    let text = std::fs::read_to_string(&inc).unwrap() + "#warning \"ooze test warning\"\n";
    std::fs::write(&inc, text).unwrap();
    let out = render_frame(&povray, &dir.0.join("frames"), 0, &s).unwrap();
    assert!(
        out.warnings.iter().any(|w| w.contains("ooze test warning")),
        "{:#?}",
        out.warnings
    );
}
