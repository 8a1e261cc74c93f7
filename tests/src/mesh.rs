//! `ooze mesh` and `ooze compare` end to end (issue 3): files written, read back by
//! independent readers (trimesh, admesh, when installed by scripts/setup.sh), settings from
//! run.json and flags, and bad input.

use crate::util::{root, temp_dir};
use ooze_io::{FrameMeta, ParticleFrame};
use ooze_mesh::{read_mesh_file, MeshFormat, MeshSettings};
use ooze_pipeline::NoProgress;
use ooze_pipeline::{compare_files, resolve_mesh};
use ooze_pipeline::{mesh, parse_frames, MeshRequest, MeshSummary};
use ooze_sim::kernel::KernelKind;
use std::path::{Path, PathBuf};
use std::process::Command;

const DX: f32 = 0.05;

/// A lattice ball of particles at `centre`, radius `r`, as frame `n`.
fn ball_frame(n: u32, centre: [f32; 3], r: f32) -> ParticleFrame {
    let m = (r / DX).ceil() as i32;
    let mut positions = Vec::new();
    for i in -m..=m {
        for j in -m..=m {
            for k in -m..=m {
                let p = [i as f32 * DX, j as f32 * DX, k as f32 * DX];
                if p[0] * p[0] + p[1] * p[1] + p[2] * p[2] <= r * r {
                    positions.push([centre[0] + p[0], centre[1] + p[1], centre[2] + p[2]]);
                }
            }
        }
    }
    let meta = FrameMeta {
        frame: n,
        time: n as f64 / 30.0,
        kernel: KernelKind::CubicSpline,
        h: 1.3 * DX,
        spacing: DX,
        rho0: 1.0,
    };
    ParticleFrame::at_rest(meta, positions, DX * DX * DX, 1.0)
}

/// A run directory with frames 0..count of a ball sinking a little each frame.
fn run_dir(name: &str, count: u32) -> PathBuf {
    let dir = temp_dir(name);
    std::fs::create_dir_all(dir.join("particles")).unwrap();
    for n in 0..count {
        let f = ball_frame(n, [0.0, 0.5 - 0.05 * n as f32, 0.0], 0.3);
        let path = dir.join(format!("particles/frame_{n:04}.ply"));
        ooze_io::write_atomic(&path, |w| ooze_io::write_frame(w, &f)).unwrap();
    }
    dir
}

fn args(dir: &Path) -> MeshRequest {
    MeshRequest::new(dir)
}

fn mesh_cmd(request: &MeshRequest) -> anyhow::Result<MeshSummary> {
    mesh(request, &NoProgress)
}

fn mesh_run(
    dir: &Path,
    settings: &MeshSettings,
    frames: Option<std::ops::RangeInclusive<u32>>,
) -> anyhow::Result<MeshSummary> {
    ooze_pipeline::mesh_run(dir, settings, frames, &NoProgress)
}

fn have(tool: &str, probe: &[&str]) -> bool {
    Command::new(tool)
        .args(probe)
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// An independent checker that is not installed: outside CI the check is skipped with a
/// note; under CI=true the test fails, so a CI run never passes without the checker.
fn missing_checker(tool: &str) {
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "{tool} is not installed and CI=true: the independent mesh check cannot run (scripts/setup.sh installs it)"
    );
    eprintln!("skipped: {tool} not installed (scripts/setup.sh); under CI=true this fails");
}

#[test]
fn meshes_are_written_and_read_back_by_independent_readers() {
    let dir = run_dir("mesh-readback", 3);
    let summary = mesh_run(&dir, &MeshSettings::default(), None).unwrap();
    assert_eq!(summary.frames.len(), 3);
    for f in &summary.frames {
        let ply = dir.join(format!("meshes/frame_{:04}.ply", f.frame));
        let stl = dir.join(format!("meshes/frame_{:04}.stl", f.frame));
        // Our own readers: same counts, closed, same volume in both formats.
        let (a, b) = (read_mesh_file(&ply).unwrap(), read_mesh_file(&stl).unwrap());
        assert_eq!(
            (a.vertices.len(), a.triangles.len()),
            (f.vertices, f.triangles)
        );
        assert_eq!(
            (b.vertices.len(), b.triangles.len()),
            (f.vertices, f.triangles)
        );
        assert_eq!(a.normals.len(), a.vertices.len(), "PLY carries normals");
        assert!(
            (a.signed_volume() - f.volume).abs() < 1e-9
                && (b.signed_volume() - f.volume).abs() < 1e-6
        );
        // trimesh (Python): counts, watertight, consistent winding, volume.
        let script = root().join("scripts/check_mesh.py");
        if have("python3", &["-c", "import trimesh"]) {
            for path in [&ply, &stl] {
                let out = Command::new("python3")
                    .arg(&script)
                    .arg(path)
                    .args([
                        "--vertices",
                        &f.vertices.to_string(),
                        "--faces",
                        &f.triangles.to_string(),
                        "--closed",
                    ])
                    .args(["--volume", &f.volume.to_string()])
                    .output()
                    .unwrap();
                assert!(
                    out.status.success(),
                    "trimesh on {}: {}",
                    path.display(),
                    String::from_utf8_lossy(&out.stderr)
                );
            }
        } else {
            missing_checker("python3 with trimesh");
        }
        // admesh (C): the STL's facets, one part, nothing to fix.
        if have("admesh", &["--version"]) {
            let out = Command::new("admesh").arg(&stl).output().unwrap();
            let text = String::from_utf8_lossy(&out.stdout);
            let field = |name: &str| -> Vec<String> {
                let line = text
                    .lines()
                    .find(|l| l.contains(name))
                    .unwrap_or_else(|| panic!("admesh: no `{name}`:\n{text}"));
                line.split(':')
                    .nth(1)
                    .unwrap()
                    .split_whitespace()
                    .map(str::to_string)
                    .collect()
            };
            assert_eq!(
                field("Number of facets"),
                vec![f.triangles.to_string(), f.triangles.to_string()],
                "{text}"
            );
            assert_eq!(field("Number of parts")[0], "1", "{text}");
            for zero in [
                "Degenerate facets",
                "Edges fixed",
                "Facets reversed",
                "Backwards edges",
                "Normals fixed",
            ] {
                assert_eq!(field(zero)[0], "0", "admesh `{zero}`:\n{text}");
            }
        } else {
            missing_checker("admesh");
        }
    }
}

#[test]
fn run_json_settings_apply_and_flags_override_them() {
    let dir = run_dir("mesh-settings", 3);
    let run_json = r#"{"scene": {"mesh": {"cell_size": 1.0, "formats": ["stl"]}}, "frames": []}"#;
    std::fs::write(dir.join("run.json"), run_json).unwrap();
    let coarse = mesh_cmd(&args(&dir)).unwrap();
    assert_eq!(coarse.settings.cell_size, 1.0);
    assert!(
        dir.join("meshes/frame_0000.stl").exists() && !dir.join("meshes/frame_0000.ply").exists()
    );
    let mut a = args(&dir);
    a.cell_size = Some(0.5);
    a.formats = Some(vec![MeshFormat::Ply]);
    a.frames = Some(parse_frames("1..1").unwrap());
    let fine = mesh_cmd(&a).unwrap();
    assert_eq!(fine.frames.len(), 1);
    assert_eq!(fine.frames[0].frame, 1);
    assert!(
        dir.join("meshes/frame_0001.ply").exists() && !dir.join("meshes/frame_0002.ply").exists()
    );
    // Half the cell: about four times the triangles.
    let ratio = fine.frames[0].triangles as f64 / coarse.frames[1].triangles as f64;
    assert!((3.0..5.5).contains(&ratio), "triangle ratio {ratio}");
    // --kernel and --smoothing-iterations reach the settings (they were once ignored).
    let mut iso = args(&dir);
    iso.kernel = Some(ooze_mesh::KernelShape::Isotropic);
    iso.smoothing_iterations = Some(0);
    let summary = mesh_cmd(&iso).unwrap();
    assert_eq!(summary.settings.kernel, ooze_mesh::KernelShape::Isotropic);
    assert_eq!(summary.settings.smoothing_iterations, 0);
}

#[test]
fn bad_settings_in_run_json_name_key_and_value() {
    let dir = run_dir("mesh-bad-json", 1);
    std::fs::write(
        dir.join("run.json"),
        r#"{"scene": {"mesh": {"cell_size": -1}}}"#,
    )
    .unwrap();
    let e = format!("{:#}", mesh_cmd(&args(&dir)).unwrap_err());
    assert!(e.contains("mesh.cell_size = -1"), "{e}");
    std::fs::write(
        dir.join("run.json"),
        r#"{"scene": {"mesh": {"cellsize": 1}}}"#,
    )
    .unwrap();
    let e = format!("{:#}", mesh_cmd(&args(&dir)).unwrap_err());
    assert!(e.contains("run.json") && e.contains("cellsize"), "{e}");
}

#[test]
fn missing_and_truncated_frames_are_errors_naming_the_file() {
    let dir = run_dir("mesh-bad-frames", 3);
    let e = format!(
        "{:#}",
        mesh_run(&dir, &MeshSettings::default(), Some(1..=5)).unwrap_err()
    );
    assert!(e.contains("frame_0003.ply") && e.contains("missing"), "{e}");
    // Cut frame 2 short: an error naming it, and no mesh (or temp file) for it.
    let path = dir.join("particles/frame_0002.ply");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 100]).unwrap();
    let e = format!(
        "{:#}",
        mesh_run(&dir, &MeshSettings::default(), None).unwrap_err()
    );
    assert!(
        e.contains("frame_0002.ply") && e.contains("truncated"),
        "{e}"
    );
    let left: Vec<String> = std::fs::read_dir(dir.join("meshes"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        !left
            .iter()
            .any(|n| n.starts_with("frame_0002") || n.ends_with(".tmp")),
        "{left:?}"
    );
    // Through the binary's entry point: a failure exit code.
    let argv: Vec<std::ffi::OsString> = vec![
        "ooze".into(),
        "mesh".into(),
        "--quiet".into(),
        dir.clone().into(),
    ];
    let code = ooze_cli::main_with_args(argv);
    assert_eq!(
        format!("{code:?}"),
        format!("{:?}", std::process::ExitCode::FAILURE)
    );
    let empty = temp_dir("mesh-no-frames");
    let e = format!(
        "{:#}",
        mesh_run(&empty, &MeshSettings::default(), None).unwrap_err()
    );
    assert!(e.contains("particles"), "{e}");
}

#[test]
fn compare_takes_files_or_run_directories_and_refuses_open_meshes() {
    let dir = run_dir("mesh-compare", 2);
    mesh_run(&dir, &MeshSettings::default(), None).unwrap();
    let a = resolve_mesh(&dir, Some(0)).unwrap();
    assert!(a.ends_with("meshes/frame_0000.ply"));
    let same = compare_files(&a, &dir.join("meshes/frame_0000.stl")).unwrap();
    assert!(
        same.hausdorff < 1e-6 && same.volume_relative_difference.abs() < 1e-6,
        "{same:?}"
    );
    // Frame 1 is frame 0 moved down by one spacing: every distance is at most DX.
    let moved = compare_files(&a, &resolve_mesh(&dir, Some(1)).unwrap()).unwrap();
    assert!(
        (moved.centroid_difference[1] + DX as f64).abs() < 1e-4,
        "{moved:?}"
    );
    assert!(
        moved.hausdorff <= DX as f64 * 1.001 && moved.hausdorff > 0.5 * DX as f64,
        "{moved:?}"
    );
    assert!(resolve_mesh(&dir, None)
        .unwrap_err()
        .to_string()
        .contains("--frame"));
    // An STL with one facet missing has no volume.
    let mesh = read_mesh_file(&a).unwrap();
    let mut open = mesh.clone();
    open.triangles.pop();
    let open_path = dir.join("open.stl");
    ooze_mesh::write_mesh_file(&open_path, &open, MeshFormat::Stl).unwrap();
    let e = format!("{:#}", compare_files(&a, &open_path).unwrap_err());
    assert!(e.contains("open.stl") && e.contains("not closed"), "{e}");
    // A PLY of points only.
    let points = dir.join("points.ply");
    std::fs::copy(dir.join("particles/frame_0000.ply"), &points).unwrap();
    let e = format!("{:#}", compare_files(&points, &a).unwrap_err());
    assert!(e.contains("points.ply") && e.contains("face"), "{e}");
}
