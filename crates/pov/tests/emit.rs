//! The emitted POV-Ray text: golden files for a tiny mesh, and the emitter's guarantees.
//! The golden files are committed and written by hand-checked runs only: `OOZE_BLESS=1`
//! rewrites them and then fails the test (a blessed run compares nothing, so it must not
//! pass), and is refused under CI=true. Read the diff before committing.

use ooze_pov::uv_sphere;
use ooze_pov::{write_frame_inc, write_scene_ini, write_scene_pov, EmitError, MeshRef};
use ooze_pov::{Camera, CameraPreset, Material, RenderSettings};
use std::path::Path;

/// A tetrahedron (sim coordinates, counter-clockwise outward), numbers with many digits.
type Tri = (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<[u32; 3]>);

fn tetra() -> Tri {
    let v = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.123456, -0.5],
    ];
    let s = 1.0 / 3f32.sqrt();
    let n = vec![
        [-s, -s, s],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, -1.0],
    ];
    // Outward in sim: the base triangle 0-1-2 lies in z = 0 with vertex 3 at z < 0, so its
    // outward side is +z: 0, 1, 2 is counter-clockwise seen from +z.
    let t = vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]];
    (v, n, t)
}

fn golden(name: &str, got: &str) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(name);
    if std::env::var_os("OOZE_BLESS").is_some() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "OOZE_BLESS is refused under CI=true: the golden files are committed, not generated"
        );
        std::fs::write(&path, got).unwrap();
        panic!(
            "blessed {}: rerun without OOZE_BLESS to compare (and read the diff)",
            path.display()
        );
    }
    let want = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (run with OOZE_BLESS=1 to create)", path.display()));
    assert_eq!(got, want, "{name} differs from {}", path.display());
}

#[test]
fn golden_tetrahedron_inc() {
    let (v, n, t) = tetra();
    let mut out = Vec::new();
    let mesh = MeshRef {
        vertices: &v,
        normals: &n,
        triangles: &t,
    };
    let stats = write_frame_inc(&mut out, 7, &mesh, 4).unwrap();
    assert_eq!(
        (stats.vertices, stats.triangles, stats.empty),
        (4, 4, false)
    );
    golden("tetra.inc", &String::from_utf8(out).unwrap());
}

#[test]
fn golden_scene_pov_and_ini() {
    let s = RenderSettings {
        material: Material::Jelly,
        ..RenderSettings::default()
    };
    let camera = Camera::from_preset(CameraPreset::SphereDrop, None, 4.0 / 3.0);
    let mut pov = Vec::new();
    write_scene_pov(&mut pov, &s, &camera).unwrap();
    golden("scene.pov", &String::from_utf8(pov).unwrap());
    let mut ini = Vec::new();
    write_scene_ini(&mut ini, &s, 0, 40).unwrap();
    golden("scene.ini", &String::from_utf8(ini).unwrap());
}

/// Parses the `vertex_vectors`, `normal_vectors` and `face_indices` of an emitted `.inc`.
type Parsed = (Vec<[f64; 3]>, Vec<[f64; 3]>, Vec<[usize; 3]>);

fn parse_inc(text: &str) -> Parsed {
    fn block<'a>(text: &'a str, name: &str) -> Vec<&'a str> {
        let start = text.find(name).unwrap_or_else(|| panic!("no {name}"));
        let body = &text[start..];
        let body = &body[body.find('{').unwrap() + 1..body.find('}').unwrap()];
        body.split('<')
            .skip(1)
            .map(|s| s.split('>').next().unwrap())
            .collect()
    }
    let nums = |s: &str| -> [f64; 3] {
        let v: Vec<f64> = s.split(',').map(|x| x.parse().unwrap()).collect();
        [v[0], v[1], v[2]]
    };
    let v = block(text, "vertex_vectors")
        .into_iter()
        .map(nums)
        .collect();
    let n = block(text, "normal_vectors")
        .into_iter()
        .map(nums)
        .collect();
    let f = block(text, "face_indices")
        .into_iter()
        .map(|s| nums(s).map(|x| x as usize))
        .collect();
    (v, n, f)
}

fn cross(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ]
}

#[test]
fn conversion_negates_z_and_keeps_triangles_facing_their_normals() {
    let m = uv_sphere([0.3, 1.5, -0.7], 1.0, 12, 24);
    let mut out = Vec::new();
    write_frame_inc(&mut out, 0, &MeshRef::from(&m), 5).unwrap();
    let (v, n, f) = parse_inc(std::str::from_utf8(&out).unwrap());
    assert_eq!(v.len(), m.vertices.len());
    assert_eq!(f.len(), m.triangles.len());
    for (i, p) in v.iter().enumerate() {
        let s = m.vertices[i];
        assert!(
            (p[0] - s[0] as f64).abs() < 1e-5 && (p[2] + s[2] as f64).abs() < 1e-5,
            "{i}"
        );
        assert!(
            (n[i][2] + m.normals[i][2] as f64).abs() < 1e-3,
            "normal {i}"
        );
    }
    // POV-Ray's mesh2 normal interpolation and inside tests take the geometric normal
    // (b - a) x (c - a) of each triangle as given: it must agree with the vertex normals
    // and point away from the sphere's centre, now at z = +0.7.
    let centre = [0.3, 1.5, 0.7];
    for t in &f {
        let g = cross(v[t[0]], v[t[1]], v[t[2]]);
        let mid = (0..3).map(|k| v[t[0]][k] - centre[k]).collect::<Vec<_>>();
        assert!(
            g[0] * mid[0] + g[1] * mid[1] + g[2] * mid[2] > 0.0,
            "{t:?} faces inwards"
        );
        let nn = n[t[0]];
        assert!(
            g[0] * nn[0] + g[1] * nn[1] + g[2] * nn[2] > 0.0,
            "{t:?} against its normal"
        );
    }
}

#[test]
fn never_writes_nan_or_bad_indices() {
    let (mut v, n, t) = tetra();
    v[2][1] = f32::NAN;
    let mesh = MeshRef {
        vertices: &v,
        normals: &n,
        triangles: &t,
    };
    let e = write_frame_inc(&mut Vec::new(), 0, &mesh, 4).unwrap_err();
    assert!(
        matches!(e, EmitError::NonFiniteVertex { index: 2, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("vertex 2 is not finite"), "{e}");

    let (v, n, mut t) = tetra();
    t[3][1] = 9;
    let mesh = MeshRef {
        vertices: &v,
        normals: &n,
        triangles: &t,
    };
    let e = write_frame_inc(&mut Vec::new(), 0, &mesh, 4)
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "triangle 3 refers to vertex 9, but the mesh has 4 vertices"
    );

    let (v, _, t) = tetra();
    let bad_n = vec![[0.0, 0.0, 0.0]; 3];
    let mesh = MeshRef {
        vertices: &v,
        normals: &bad_n,
        triangles: &t,
    };
    assert!(write_frame_inc(&mut Vec::new(), 0, &mesh, 4).is_err());
}

#[test]
fn bad_normals_are_repaired_from_the_faces() {
    let (v, mut n, t) = tetra();
    n[1] = [f32::NAN, 0.0, 0.0];
    n[2] = [0.0, 0.0, 0.0];
    let mesh = MeshRef {
        vertices: &v,
        normals: &n,
        triangles: &t,
    };
    let mut out = Vec::new();
    let stats = write_frame_inc(&mut out, 0, &mesh, 4).unwrap();
    assert_eq!(stats.repaired_normals, 2);
    let text = String::from_utf8(out).unwrap();
    assert!(!text.to_lowercase().contains("nan"), "{text}");
    let (_, nn, _) = parse_inc(&text);
    for m in &nn {
        let l = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
        assert!((l - 1.0).abs() < 2e-3, "{m:?}");
    }
    // Vertex 1 = (1, 0, 0) sits on the +x side of the tetrahedron: its repaired normal too.
    assert!(nn[1][0] > 0.3, "{:?}", nn[1]);
}

#[test]
fn empty_and_degenerate_meshes_declare_no_fluid() {
    for (v, t) in [
        (vec![], vec![]),
        // Vertices closer than the rounding: every triangle has zero area once written.
        (
            vec![[0.0, 0.0, 0.0], [0.00001, 0.0, 0.0], [0.0, 0.00002, 0.0]],
            vec![[0u32, 1, 2]],
        ),
    ] {
        let mesh = MeshRef {
            vertices: &v,
            normals: &[],
            triangles: &t,
        };
        let mut out = Vec::new();
        let stats = write_frame_inc(&mut out, 3, &mesh, 4).unwrap();
        assert!(stats.empty);
        assert_eq!(stats.dropped_degenerate, t.len());
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains("#declare Fluid_Present = false;"), "{text}");
        assert!(!text.contains("mesh2"), "{text}");
    }
}

#[test]
fn every_material_text_is_distinct_and_translucent_ones_filter() {
    let mut seen = std::collections::HashSet::new();
    for m in Material::ALL {
        let t = ooze_pov::material_text(m, m.base_color());
        assert!(seen.insert(t.clone()));
        assert_eq!(t.contains("filter"), m.is_translucent(), "{m}: {t}");
    }
}
