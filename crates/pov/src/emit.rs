//! POV-Ray 3.6 scene files: one `frame_NNNN.inc` per mesh frame (the surface as a `mesh2`),
//! and one `scene.pov` + `scene.ini` for the whole animation.
//!
//! Handedness: ooze's simulation is right-handed with `y` up; POV-Ray is left-handed. Every
//! vertex and normal is converted by negating `z`, and every triangle's winding is flipped
//! (`[a, b, c] -> [a, c, b]`) so that counter-clockwise-outward triangles stay outward.

use crate::camera::{to_pov, Camera};
use crate::error::EmitError;
use crate::number::{fits, push_fixed, push_scaled, scaled};
use crate::settings::{Material, RenderSettings};
use std::io::Write;

/// A surface mesh as plain data, in sim coordinates (right-handed, `y` up, metres).
#[derive(Clone, Copy, Debug)]
pub struct MeshRef<'a> {
    pub vertices: &'a [[f32; 3]],
    /// One unit normal per vertex, or empty (then computed from the triangles).
    pub normals: &'a [[f32; 3]],
    /// Counter-clockwise seen from outside.
    pub triangles: &'a [[u32; 3]],
}

impl<'a> From<&'a ooze_sim::Mesh> for MeshRef<'a> {
    /// Borrows an owned mesh for the emitter.
    fn from(m: &'a ooze_sim::Mesh) -> Self {
        MeshRef {
            vertices: &m.vertices,
            normals: &m.normals,
            triangles: &m.triangles,
        }
    }
}

/// What [`write_frame_inc`] wrote.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct IncStats {
    pub vertices: usize,
    pub triangles: usize,
    /// Triangles left out because they have zero area once rounded (POV-Ray would warn).
    pub dropped_degenerate: usize,
    /// Vertex normals that were missing, zero or not finite, replaced by the area-weighted
    /// normal of the triangles around the vertex.
    pub repaired_normals: usize,
    /// No triangle left: the `.inc` declares `Fluid_Present = false` and no `Fluid`.
    pub empty: bool,
}

/// Digits after the point for normal components (angular error below 0.001 rad).
pub(crate) const NORMAL_DECIMALS: u8 = 3;

/// Writes the `.inc` of one frame: `#declare Fluid_Present`, and, if any triangle is left,
/// `#declare Fluid = mesh2 { vertex_vectors, normal_vectors, face_indices }` in POV-Ray's
/// left-handed coordinates, vertices rounded to `decimals` digits (metres).
///
/// Never writes NaN or an empty `mesh2`: non-finite vertices and bad indices are errors;
/// a mesh without triangles gives an `.inc` without `Fluid` (`stats.empty`).
pub fn write_frame_inc<W: Write>(
    w: &mut W,
    frame: u32,
    mesh: &MeshRef<'_>,
    decimals: u8,
) -> Result<IncStats, EmitError> {
    write_frame_inc_colored(w, frame, mesh, decimals, None)
}

/// [`write_frame_inc`] with per-vertex colours: `levels[i]` (0 to 31, see
/// [`crate::color_level`]) picks vertex `i`'s colour from a `texture_list` of the
/// viridis map, each entry `texture { pigment { rgb ... } finish { Fluid_Finish } }`
/// (`scene.pov` declares `Fluid_Finish` before the include); POV-Ray blends the three
/// vertex colours across each triangle.
pub fn write_frame_inc_colored<W: Write>(
    w: &mut W,
    frame: u32,
    mesh: &MeshRef<'_>,
    decimals: u8,
    levels: Option<&[u32]>,
) -> Result<IncStats, EmitError> {
    check_inputs(mesh, decimals, levels)?;
    let n = mesh.vertices.len();
    let q = rounded_vertices(mesh, decimals)?;
    let mut stats = IncStats::default();
    let faces = kept_faces(mesh, &q, &mut stats)?;

    let mut out = Vec::with_capacity(64 + 40 * n + 20 * faces.len());
    writeln!(
        out,
        "// ooze frame {frame}: surface mesh in POV-Ray coordinates (sim z negated, winding flipped)"
    )?;
    writeln!(out, "#declare Fluid_Frame = {frame};")?;
    if faces.is_empty() {
        stats.empty = true;
        writeln!(
            out,
            "#declare Fluid_Present = false; // no surface in this frame"
        )?;
        w.write_all(&out)?;
        return Ok(stats);
    }
    writeln!(out, "#declare Fluid_Present = true;")?;
    writeln!(out, "#declare Fluid = mesh2 {{")?;
    write_vertex_vectors(w, &mut out, &q, decimals)?;
    // Normals in POV-Ray coordinates; repaired where missing or degenerate.
    let normals = pov_normals(mesh, &q, &faces, &mut stats.repaired_normals);
    write_normal_vectors(w, &mut out, &normals)?;
    if levels.is_some() {
        write_texture_list(&mut out)?;
    }
    write_face_indices(w, &mut out, &faces, levels)?;
    writeln!(out, "}}")?;
    w.write_all(&out)?;
    stats.vertices = n;
    stats.triangles = faces.len();
    Ok(stats)
}

/// One colour level per vertex, decimals in 1..=7, one normal per vertex or none.
fn check_inputs(mesh: &MeshRef<'_>, decimals: u8, levels: Option<&[u32]>) -> Result<(), EmitError> {
    if let Some(l) = levels {
        if l.len() != mesh.vertices.len() {
            return Err(EmitError::LevelCount {
                levels: l.len(),
                vertices: mesh.vertices.len(),
            });
        }
    }
    if !(1..=7).contains(&decimals) {
        return Err(EmitError::Settings(crate::error::SettingsError::new(
            "render.decimals",
            decimals,
            "must be between 1 and 7",
        )));
    }
    let n = mesh.vertices.len();
    if !mesh.normals.is_empty() && mesh.normals.len() != n {
        return Err(EmitError::NormalCount {
            normals: mesh.normals.len(),
            vertices: n,
        });
    }
    Ok(())
}

/// The vertices in POV-Ray coordinates, rounded, as integers in units of 10^-decimals.
fn rounded_vertices(mesh: &MeshRef<'_>, decimals: u8) -> Result<Vec<[i64; 3]>, EmitError> {
    let mut q = Vec::with_capacity(mesh.vertices.len());
    for (index, v) in mesh.vertices.iter().enumerate() {
        if !v.iter().all(|c| c.is_finite()) {
            return Err(EmitError::NonFiniteVertex { index, value: *v });
        }
        if !v.iter().all(|&c| fits(c as f64, decimals)) {
            return Err(EmitError::VertexOutOfRange {
                index,
                value: *v,
                decimals,
            });
        }
        let p = to_pov([v[0] as f64, v[1] as f64, v[2] as f64]);
        q.push([
            scaled(p[0], decimals),
            scaled(p[1], decimals),
            scaled(p[2], decimals),
        ]);
    }
    Ok(q)
}

/// The triangles with their winding flipped (POV-Ray's left-handed frame), those of zero
/// area once rounded left out (counted in `stats`).
fn kept_faces(
    mesh: &MeshRef<'_>,
    q: &[[i64; 3]],
    stats: &mut IncStats,
) -> Result<Vec<[u32; 3]>, EmitError> {
    let n = mesh.vertices.len();
    let mut faces = Vec::with_capacity(mesh.triangles.len());
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for &index in tri {
            if index as usize >= n {
                return Err(EmitError::IndexOutOfRange {
                    triangle: t,
                    index,
                    vertices: n,
                });
            }
        }
        let flipped = [tri[0], tri[2], tri[1]];
        if face_cross(q, flipped) == [0, 0, 0] {
            stats.dropped_degenerate += 1;
        } else {
            faces.push(flipped);
        }
    }
    Ok(faces)
}

/// Hands `out` to `w` once it holds more than 1 MiB.
fn flush_large<W: Write>(w: &mut W, out: &mut Vec<u8>) -> Result<(), EmitError> {
    if out.len() > 1 << 20 {
        w.write_all(out)?;
        out.clear();
    }
    Ok(())
}

fn write_vertex_vectors<W: Write>(
    w: &mut W,
    out: &mut Vec<u8>,
    q: &[[i64; 3]],
    decimals: u8,
) -> Result<(), EmitError> {
    let n = q.len();
    writeln!(out, "vertex_vectors {{ {n},")?;
    for (i, p) in q.iter().enumerate() {
        push_vec_scaled(out, *p, decimals);
        out.extend_from_slice(if i + 1 < n { b",\n" } else { b"\n" });
        flush_large(w, out)?;
    }
    writeln!(out, "}}")?;
    Ok(())
}

fn write_normal_vectors<W: Write>(
    w: &mut W,
    out: &mut Vec<u8>,
    normals: &[[f64; 3]],
) -> Result<(), EmitError> {
    let n = normals.len();
    writeln!(out, "normal_vectors {{ {n},")?;
    for (i, m) in normals.iter().enumerate() {
        out.push(b'<');
        for (k, c) in m.iter().enumerate() {
            if k > 0 {
                out.push(b',');
            }
            push_fixed(out, *c, NORMAL_DECIMALS);
        }
        out.push(b'>');
        out.extend_from_slice(if i + 1 < n { b",\n" } else { b"\n" });
        flush_large(w, out)?;
    }
    writeln!(out, "}}")?;
    Ok(())
}

/// The viridis map as a `texture_list` of [`crate::colormap::LEVELS`] entries.
fn write_texture_list(out: &mut Vec<u8>) -> Result<(), EmitError> {
    let k = crate::colormap::LEVELS;
    writeln!(out, "texture_list {{ {k},")?;
    for i in 0..k {
        let c = crate::colormap::viridis(i as f64 / (k - 1) as f64)
            .map(crate::colormap::srgb_to_linear);
        writeln!(
            out,
            "texture {{ pigment {{ rgb {} }} finish {{ Fluid_Finish }} }}{}",
            vec3(c, 4),
            if i + 1 < k { "," } else { "" }
        )?;
    }
    writeln!(out, "}}")?;
    Ok(())
}

/// `face_indices`, each face followed by its vertices' colour levels when there are any.
fn write_face_indices<W: Write>(
    w: &mut W,
    out: &mut Vec<u8>,
    faces: &[[u32; 3]],
    levels: Option<&[u32]>,
) -> Result<(), EmitError> {
    writeln!(out, "face_indices {{ {},", faces.len())?;
    let mut ibuf = itoa_buf();
    for (i, f) in faces.iter().enumerate() {
        out.push(b'<');
        for (k, &c) in f.iter().enumerate() {
            if k > 0 {
                out.push(b',');
            }
            push_u32(out, c, &mut ibuf);
        }
        out.push(b'>');
        if let Some(l) = levels {
            for &c in f {
                out.push(b',');
                push_u32(out, l[c as usize], &mut ibuf);
            }
        }
        out.extend_from_slice(if i + 1 < faces.len() { b",\n" } else { b"\n" });
        flush_large(w, out)?;
    }
    writeln!(out, "}}")?;
    Ok(())
}

/// Cross product of a triangle's edges, exact on the rounded integer coordinates.
fn face_cross(q: &[[i64; 3]], t: [u32; 3]) -> [i128; 3] {
    let a = q[t[0] as usize];
    let b = q[t[1] as usize];
    let c = q[t[2] as usize];
    let e1 = [
        (b[0] - a[0]) as i128,
        (b[1] - a[1]) as i128,
        (b[2] - a[2]) as i128,
    ];
    let e2 = [
        (c[0] - a[0]) as i128,
        (c[1] - a[1]) as i128,
        (c[2] - a[2]) as i128,
    ];
    [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ]
}

/// Unit normals in POV-Ray coordinates. Given normals are converted (z negated);
/// missing, zero or non-finite ones get the area-weighted normal of their triangles.
/// For the reflection R = diag(1, 1, -1), (Ru) x (Rv) = -R(u x v), so the cross product of
/// the *flipped* triangle in POV-Ray coordinates is R times the sim outward normal: outward.
fn pov_normals(
    mesh: &MeshRef<'_>,
    q: &[[i64; 3]],
    faces: &[[u32; 3]],
    repaired: &mut usize,
) -> Vec<[f64; 3]> {
    let n = q.len();
    let mut out = vec![[0.0f64; 3]; n];
    let mut bad = vec![false; n];
    for i in 0..n {
        let m = mesh
            .normals
            .get(i)
            .map(|m| to_pov([m[0] as f64, m[1] as f64, m[2] as f64]));
        match m.and_then(unit) {
            Some(u) => out[i] = u,
            None => bad[i] = true,
        }
    }
    if bad.iter().any(|&b| b) {
        let mut acc = vec![[0.0f64; 3]; n];
        for &f in faces {
            let c = face_cross(q, f);
            let c = [c[0] as f64, c[1] as f64, c[2] as f64];
            for &v in &f {
                for k in 0..3 {
                    acc[v as usize][k] += c[k];
                }
            }
        }
        for i in 0..n {
            if bad[i] {
                *repaired += 1;
                out[i] = unit(acc[i]).unwrap_or([0.0, 1.0, 0.0]);
            }
        }
    }
    out
}

fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (l.is_finite() && l > 1e-20).then(|| [v[0] / l, v[1] / l, v[2] / l])
}

fn push_vec_scaled(out: &mut Vec<u8>, p: [i64; 3], decimals: u8) {
    out.push(b'<');
    push_scaled(out, p[0], decimals);
    out.push(b',');
    push_scaled(out, p[1], decimals);
    out.push(b',');
    push_scaled(out, p[2], decimals);
    out.push(b'>');
}

fn itoa_buf() -> [u8; 10] {
    [0; 10]
}

fn push_u32(out: &mut Vec<u8>, mut v: u32, buf: &mut [u8; 10]) {
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    out.extend_from_slice(&buf[i..]);
}

fn num(v: f64, decimals: u8) -> String {
    let mut out = Vec::new();
    push_fixed(&mut out, v, decimals);
    String::from_utf8(out).expect("ascii")
}

fn vec3(v: [f64; 3], decimals: u8) -> String {
    let mut out = Vec::new();
    out.push(b'<');
    for (k, c) in v.iter().enumerate() {
        if k > 0 {
            out.push(b',');
        }
        push_fixed(&mut out, *c, decimals);
    }
    out.push(b'>');
    String::from_utf8(out).expect("ascii")
}

/// The RGB background colour of every scene (linear, no gamma).
pub const BACKGROUND: [f64; 3] = [0.70, 0.80, 0.95];

/// The finish of a material preset (used for meshes coloured by an attribute).
pub(crate) fn material_finish(material: Material) -> &'static str {
    match material {
        Material::Clay => "ambient .12 diffuse .75 specular .12 roughness .08",
        Material::Jelly => "ambient .1 diffuse .6 specular .9 roughness .003",
        Material::Toothpaste => "ambient .15 diffuse .65 specular .6 roughness .01 phong .3",
        Material::Honey => "ambient .1 diffuse .6 specular .8 roughness .005",
    }
}

/// The texture and interior of a material preset with base colour `c`, as POV-Ray 3.6 text.
pub fn material_text(material: Material, c: [f64; 3]) -> String {
    let rgb = vec3(c, 3);
    match material {
        Material::Clay => format!(
            "#declare Fluid_Texture = texture {{\n  pigment {{ color rgb {rgb} }}\n  \
             finish {{ ambient .12 diffuse .75 specular .12 roughness .08 }}\n}}\n\
             #declare Fluid_Interior = interior {{ ior 1 }}\n"
        ),
        Material::Jelly => format!(
            "#declare Fluid_Texture = texture {{\n  pigment {{ color rgb {rgb} filter .6 }}\n  \
             finish {{ ambient .05 diffuse .35 specular .9 roughness .003 reflection .08 }}\n}}\n\
             #declare Fluid_Interior = interior {{ ior 1.35 }}\n"
        ),
        Material::Toothpaste => format!(
            "#declare Fluid_Texture = texture {{\n  pigment {{ color rgb {rgb} }}\n  \
             finish {{ ambient .15 diffuse .65 specular .6 roughness .01 phong .3 }}\n}}\n\
             #declare Fluid_Interior = interior {{ ior 1 }}\n"
        ),
        Material::Honey => format!(
            "#declare Fluid_Texture = texture {{\n  pigment {{ color rgb {rgb} filter .5 }}\n  \
             finish {{ ambient .08 diffuse .45 specular .8 roughness .005 reflection .1 }}\n}}\n\
             #declare Fluid_Interior = interior {{ ior 1.5 }}\n"
        ),
    }
}

/// Writes `scene.pov`: version, camera, lights, background, floor, the material, and the
/// fluid of the frame being rendered (`frame_NNNN.inc` by `frame_number`, or by
/// `Ooze_Frame` when declared on the command line).
pub fn write_scene_pov<W: Write>(
    w: &mut W,
    settings: &RenderSettings,
    camera: &Camera,
) -> Result<(), EmitError> {
    let loc = vec3(to_pov(camera.location), 3);
    let at = vec3(to_pov(camera.look_at), 3);
    // Lights in sim coordinates: a key light above-left-front with shadows, a soft fill.
    let key = vec3(to_pov([-6.0, 10.0, 8.0]), 3);
    let fill = vec3(to_pov([7.0, 4.0, 6.0]), 3);
    let mut s = String::new();
    s.push_str(
        "// ooze scene (POV-Ray 3.6). Generated; edits are overwritten by `ooze render`.\n\
         // All frames: cd RUN_DIR/frames && povray ../pov/scene.ini\n\
         // One frame:  cd RUN_DIR/frames && povray ../pov/scene.ini +SF12 +EF12\n\
         // Coordinates are POV-Ray's (left-handed): sim z is negated.\n\
         #version 3.6;\n\
         global_settings { assumed_gamma 1.0 max_trace_level 10 }\n\
         #ifndef (Ooze_Frame) #declare Ooze_Frame = frame_number; #end\n",
    );
    if settings.color_by.is_some() {
        // The coloured meshes' texture_list refers to it, so it comes before the include.
        s.push_str(&format!(
            "#declare Fluid_Finish = finish {{ {} }}\n",
            material_finish(settings.material)
        ));
    }
    s.push_str("#include concat(\"frame_\", str(Ooze_Frame, -4, 0), \".inc\")\n");
    s.push_str(&format!(
        "camera {{\n  perspective\n  location {loc}\n  right x*image_width/image_height\n  \
         up y\n  angle {}\n  look_at {at}\n}}\n",
        num(camera.angle, 3)
    ));
    s.push_str(&format!("light_source {{ {key} color rgb <1,1,1> }}\n"));
    s.push_str(&format!(
        "light_source {{ {fill} color rgb <.35,.35,.35> shadowless }}\n"
    ));
    s.push_str(&format!(
        "background {{ color rgb {} }}\n",
        vec3(BACKGROUND, 3)
    ));
    if settings.floor {
        s.push_str(
            "plane {\n  y, 0\n  pigment { checker color rgb <.85,.85,.82> color rgb <.6,.6,.58> \
             scale .5 }\n  finish { ambient .25 diffuse .7 }\n}\n",
        );
    }
    s.push_str(&material_text(settings.material, settings.fluid_color()));
    if settings.color_by.is_some() {
        // Opaque, coloured per vertex by the mesh's own texture_list.
        s.push_str("#if (Fluid_Present)\n  object { Fluid }\n#end\n");
    } else {
        s.push_str(
            "#if (Fluid_Present)\n  object { Fluid texture { Fluid_Texture } interior { Fluid_Interior } }\n#end\n",
        );
    }
    w.write_all(s.as_bytes())?;
    Ok(())
}

/// Writes `scene.ini` for the animation `first..=last`, to be run from `RUN_DIR/frames`.
pub fn write_scene_ini<W: Write>(
    w: &mut W,
    settings: &RenderSettings,
    first: u32,
    last: u32,
) -> Result<(), EmitError> {
    let mut s = String::new();
    s.push_str(
        "; ooze animation. Generated; edits are overwritten by `ooze render`.\n\
         ; All frames: cd RUN_DIR/frames && povray ../pov/scene.ini\n\
         ; One frame:  cd RUN_DIR/frames && povray ../pov/scene.ini +SF12 +EF12\n\
         Input_File_Name=../pov/scene.pov\n\
         Library_Path=../pov\n\
         Output_File_Name=frame_.png\n\
         Output_File_Type=N\n\
         Display=off\n",
    );
    s.push_str(&format!("Initial_Frame={first}\nFinal_Frame={last}\n"));
    s.push_str(&format!(
        "Width={}\nHeight={}\n",
        settings.width, settings.height
    ));
    s.push_str(&format!("Quality={}\n", settings.quality));
    if settings.antialias {
        let t = num(settings.antialias_threshold, 3);
        s.push_str(&format!("Antialias=on\nAntialias_Threshold={t}\n"));
    } else {
        s.push_str("Antialias=off\n");
    }
    w.write_all(s.as_bytes())?;
    Ok(())
}
