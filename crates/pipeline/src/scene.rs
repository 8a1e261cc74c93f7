//! Scene files: TOML, `version = 1`, documented key by key in `scenes/README.md`.
//!
//! Loading checks everything before anything is written: syntax, unknown keys, types,
//! ranges (via `SimConfig::validate`), the mesh files a body needs (present and closed),
//! and whether the particle count fits in memory.

mod error;

pub use error::{Location, SceneError};

use ooze_sim::Body;
use ooze_sim::Mesh;
use ooze_sim::{
    ConfigError, Discretisation, Domain, InitialState, Material, SimConfig, Solver, TimeSettings,
};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What loading a scene returns.
type Result<T, E = SceneError> = std::result::Result<T, E>;

/// The scene-file format version this build reads.
pub(crate) const SCENE_VERSION: u32 = 1;

/// A scene file as parsed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Format version; must be 1.
    pub version: u32,
    /// Short name, used for the default output folder and figure labels.
    #[serde(default)]
    pub name: Option<String>,
    /// Free text.
    #[serde(default)]
    pub description: Option<String>,
    pub material: Material,
    pub particles: Discretisation,
    pub domain: Domain,
    pub time: TimeSettings,
    /// `[solver]`: the pressure solver (`ooze_sim::Solver`).
    #[serde(default)]
    pub solver: Solver,
    /// The bodies of material (`[[body]]`), at least one.
    #[serde(rename = "body")]
    pub bodies: Vec<Body>,
    /// Solid walls of fixed particles (`[[wall]]`, same shapes as a body), each moving
    /// rigidly at its `velocity`; see `crates/sim/src/walls.rs`.
    #[serde(rename = "wall", default, skip_serializing_if = "Vec::is_empty")]
    pub walls: Vec<Body>,
    /// `[mesh]`: surface extraction after the run.
    #[serde(default)]
    pub mesh: ooze_mesh::MeshSettings,
    /// `[render]`: POV-Ray scenes and pictures after meshing.
    #[serde(default)]
    pub render: ooze_pov::RenderSettings,
    /// `[output]`: which particle-frame files `ooze run` writes, and its checkpoints.
    #[serde(default)]
    pub output: OutputSettings,
}

/// A particle-frame file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ParticleFormat {
    /// `particles/frame_NNNN.ply`: binary PLY with ooze's header (what `ooze mesh` reads
    /// fastest; splashsurf reads it too).
    Ply,
    /// `particles/frame_NNNN.vtu` (binary VTK XML) and `particles.pvd` (the frames with
    /// their times), for ParaView.
    Vtu,
}

/// `[output]` of a scene file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSettings {
    /// Particle-frame formats, any of `"ply"`, `"vtu"`. Default both.
    pub particle_formats: Vec<ParticleFormat>,
    /// Write a checkpoint (`checkpoint.bin`, the whole state) every this many frames
    /// (>= 1); one is always written after the last frame. Default: a quarter of the
    /// run's frames (at least 1), i.e. about four per run.
    pub checkpoint_every: Option<u32>,
}

impl Default for OutputSettings {
    fn default() -> Self {
        OutputSettings {
            particle_formats: vec![ParticleFormat::Ply, ParticleFormat::Vtu],
            checkpoint_every: None,
        }
    }
}

impl OutputSettings {
    /// The checkpoint interval (frames) for a run of `frames` frames.
    pub fn checkpoint_interval(&self, frames: u32) -> u32 {
        self.checkpoint_every.unwrap_or(frames.div_ceil(4)).max(1)
    }
}

impl SceneFile {
    /// The simulator's part of the scene.
    pub fn sim_config(&self) -> SimConfig {
        SimConfig {
            material: self.material.clone(),
            particles: self.particles.clone(),
            domain: self.domain.clone(),
            time: self.time.clone(),
            solver: self.solver.clone(),
        }
    }
}

/// A loaded scene: the file, where it came from, and its bodies' surfaces.
#[derive(Clone, Debug)]
pub struct Scene {
    pub path: PathBuf,
    pub file: SceneFile,
    /// The surface of each `mesh` body, by body index (None for analytic shapes).
    pub surfaces: Vec<Option<Mesh>>,
    /// The same for each `[[wall]]`.
    pub wall_surfaces: Vec<Option<Mesh>>,
    /// What loading noticed and mended, for the caller to show (a mesh wound inward and
    /// turned outward); [`crate::run::run`] passes them to its progress as notes.
    pub notes: Vec<String>,
}

impl Scene {
    /// The scene's name: its `name` key, else the file stem.
    pub fn name(&self) -> String {
        self.file.name.clone().unwrap_or_else(|| {
            self.path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        })
    }

    /// Reads, parses and checks the scene at `path`. `resolution` overrides
    /// `particles.resolution`.
    pub fn load(path: &Path, resolution: Option<f64>) -> Result<Scene> {
        Scene::load_with_overrides(path, resolution, &[])
    }

    /// As [`Scene::load`], with scene keys set first: each `(key, value)` replaces (or adds)
    /// the value at a dotted key path such as `material.mu`, `time.cfl` or `body.0.radius`
    /// (an array element by index) in the parsed file, before it is checked. An error names
    /// the key and the value: a key outside the schema, a value of the wrong type, or one out
    /// of range. `resolution`, when given, is applied after the overrides.
    pub fn load_with_overrides(
        path: &Path,
        resolution: Option<f64>,
        overrides: &[(String, toml::Value)],
    ) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Read {
            file: path.to_path_buf(),
            source,
        })?;
        let mut file = parse_with_overrides(path, &text, overrides)?;
        if let Some(r) = resolution {
            file.particles.resolution = r;
        }
        check_file(path, &file)?;
        let mut notes = Vec::new();
        let (surfaces, wall_surfaces) = load_surfaces(path, &file, &mut notes)?;
        let scene = Scene {
            path: path.to_path_buf(),
            file,
            surfaces,
            wall_surfaces,
            notes,
        };
        scene.check_memory()?;
        Ok(scene)
    }

    /// Estimated particle count, fluid and walls, from the volumes (before sampling).
    pub fn estimated_particles(&self) -> f64 {
        let dx = self.file.particles.effective_spacing();
        let bodies = self.file.bodies.iter().zip(&self.surfaces);
        let walls = self.file.walls.iter().zip(&self.wall_surfaces);
        bodies
            .chain(walls)
            .map(|(b, s)| b.volume(s.as_ref().map(Mesh::signed_volume)) / dx.powi(3))
            .sum()
    }

    /// Refuses a spacing whose particles would not fit in the memory available
    /// ([`SimConfig::memory_estimate`]).
    fn check_memory(&self) -> Result<()> {
        let n = self.estimated_particles();
        let estimate = self.file.sim_config().memory_estimate(n);
        let need = estimate.bytes;
        let avail = available_memory_bytes();
        if need > avail || !need.is_finite() {
            return Err(SceneError::TooManyParticles {
                file: self.path.clone(),
                spacing: self.file.particles.spacing,
                resolution: self.file.particles.resolution,
                particles: n,
                cells: estimate.grid_cells,
                need_bytes: need,
                available_bytes: avail,
            });
        }
        Ok(())
    }

    /// Samples the bodies into the initial particle set.
    pub fn initial_state(&self) -> InitialState {
        let dx = self.file.particles.effective_spacing();
        let mut s = InitialState::default();
        let sampling = self.file.particles.sampling;
        for (body, surface) in self.file.bodies.iter().zip(&self.surfaces) {
            let pts = body.sample_with(dx, surface.as_ref(), sampling);
            let v = glam::DVec3::from(body.velocity());
            s.velocities.extend(std::iter::repeat_n(v, pts.len()));
            s.positions.extend(pts);
        }
        for (wall, surface) in self.file.walls.iter().zip(&self.wall_surfaces) {
            let pts = wall.sample(dx, surface.as_ref());
            let v = glam::DVec3::from(wall.velocity());
            s.wall_velocities.extend(std::iter::repeat_n(v, pts.len()));
            s.wall_positions.extend(pts);
        }
        s
    }
}

/// Parses `text` (the file at `path`) and sets the `overrides`, each checked against the
/// schema as it is set.
fn parse_with_overrides(
    path: &Path,
    text: &str,
    overrides: &[(String, toml::Value)],
) -> Result<SceneFile> {
    let parse_error = |e: toml::de::Error| SceneError::parse(path, text, &e);
    if overrides.is_empty() {
        return toml::from_str(text).map_err(parse_error);
    }
    let override_error = |key: &str, value: &toml::Value, why: String| SceneError::Override {
        file: path.to_path_buf(),
        key: key.to_string(),
        value: value.to_string(),
        why,
    };
    let mut table: toml::Table = toml::from_str(text).map_err(parse_error)?;
    // The file as the schema sees it, defaults filled in: it says which keys hold
    // floats, so that `--vary time.cfl=1` means 1.0.
    let parsed: SceneFile = toml::from_str(text).map_err(parse_error)?;
    let schema = serde_json::to_value(&parsed).map_err(|e| SceneError::Parse {
        file: path.to_path_buf(),
        at: None,
        message: e.to_string(),
    })?;
    for (key, value) in overrides {
        set_key(&mut table, &schema, key, value.clone())
            .map_err(|why| override_error(key, value, why))?;
        let check: std::result::Result<SceneFile, toml::de::Error> =
            toml::Value::Table(table.clone()).try_into();
        if let Err(e) = check {
            return Err(override_error(key, value, e.message().trim_end().into()));
        }
    }
    toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| SceneError::Parse {
            file: path.to_path_buf(),
            at: None,
            message: e.message().trim_end().to_string(),
        })
}

/// A refused setting of the scene at `path` as a [`SceneError::Invalid`].
fn invalid(path: &Path, e: ConfigError) -> SceneError {
    SceneError::Invalid {
        file: path.to_path_buf(),
        key: e.key,
        value: e.value,
        why: e.reason,
    }
}

/// Checks the parsed file: its version, the simulator's settings, the output keys, and
/// each body and wall (`Body::check`, `Body::check_wall_thickness`).
fn check_file(path: &Path, file: &SceneFile) -> Result<()> {
    let invalid = |e: ConfigError| invalid(path, e);
    if file.version != SCENE_VERSION {
        return Err(invalid(ConfigError::new(
            "version",
            file.version,
            format!("this ooze reads scene version {SCENE_VERSION}"),
        )));
    }
    file.sim_config().validate().map_err(invalid)?;
    if file.output.checkpoint_every == Some(0) {
        return Err(invalid(ConfigError::new(
            "output.checkpoint_every",
            0,
            "must be at least 1 (frames)",
        )));
    }
    if file.bodies.is_empty() {
        return Err(SceneError::Missing {
            file: path.to_path_buf(),
            key: "body".into(),
            why: "the scene needs at least one [[body]]".into(),
        });
    }
    for (i, body) in file.bodies.iter().enumerate() {
        body.check(&format!("body[{i}]")).map_err(invalid)?;
    }
    let h = file.particles.h();
    for (i, wall) in file.walls.iter().enumerate() {
        let key = format!("wall[{i}]");
        wall.check(&key)
            .and_then(|()| wall.check_wall_thickness(&key, h))
            .map_err(invalid)?;
    }
    Ok(())
}

/// The surfaces of the `mesh` bodies and walls (None for the analytic shapes), each read
/// and checked; notes about them go to `notes`.
#[allow(clippy::type_complexity)]
fn load_surfaces(
    path: &Path,
    file: &SceneFile,
    notes: &mut Vec<String>,
) -> Result<(Vec<Option<Mesh>>, Vec<Option<Mesh>>)> {
    let base = path.parent().unwrap_or(Path::new("."));
    let mut surfaces = Vec::new();
    for (i, body) in file.bodies.iter().enumerate() {
        surfaces.push(load_surface(
            path,
            base,
            body,
            &format!("body[{i}]"),
            notes,
        )?);
    }
    let mut wall_surfaces = Vec::new();
    for (i, wall) in file.walls.iter().enumerate() {
        wall_surfaces.push(load_surface(
            path,
            base,
            wall,
            &format!("wall[{i}]"),
            notes,
        )?);
    }
    Ok((surfaces, wall_surfaces))
}

/// Parses `KEY=VALUE`: the value is read as a TOML value (`0.1`, `2`, `true`, `[1, 2, 3]`,
/// `"text"`), and taken as a bare string where it is not one (`wendland_c2`).
pub fn parse_assignment(s: &str) -> std::result::Result<(String, toml::Value), String> {
    let (key, value) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}` is not KEY=VALUE"))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(format!("`{s}` has no key before `=`"));
    }
    Ok((key.to_string(), parse_value(value)?))
}

/// A command-line value as TOML, or as a bare string where it does not parse as TOML.
pub fn parse_value(s: &str) -> std::result::Result<toml::Value, String> {
    let s = s.trim();
    if s.is_empty() {
        return Err("empty value".into());
    }
    match toml::from_str::<toml::Table>(&format!("v = {s}")) {
        Ok(mut t) => Ok(t.remove("v").expect("the key just parsed")),
        Err(_) => Ok(toml::Value::String(s.to_string())),
    }
}

/// Sets `key` (dotted path; numbers index arrays) in `table` to `value`. `schema` is the
/// parsed scene as JSON, used to tell a float key from an integer one.
fn set_key(
    table: &mut toml::Table,
    schema: &serde_json::Value,
    key: &str,
    mut value: toml::Value,
) -> std::result::Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("not a key path (expected names joined by dots, e.g. material.mu)".into());
    }
    // Where the schema holds a float, an integer means that float.
    let mut node = Some(schema);
    for p in &parts {
        node = node.and_then(|n| match n {
            serde_json::Value::Object(m) => m.get(*p),
            serde_json::Value::Array(a) => p.parse::<usize>().ok().and_then(|i| a.get(i)),
            _ => None,
        });
    }
    if let (Some(serde_json::Value::Number(n)), toml::Value::Integer(i)) = (node, &value) {
        if n.is_f64() {
            value = toml::Value::Float(*i as f64);
        }
    }
    set_in(table, &parts, 0, value)
}

/// Sets `parts[depth..]` below `table`, creating tables for absent sections (the schema
/// check that follows rejects a section that does not exist).
fn set_in(
    table: &mut toml::Table,
    parts: &[&str],
    depth: usize,
    value: toml::Value,
) -> std::result::Result<(), String> {
    let p = parts[depth];
    if depth + 1 == parts.len() {
        table.insert(p.to_string(), value);
        return Ok(());
    }
    let child = table
        .entry(p.to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    set_value(child, parts, depth + 1, value)
}

fn set_value(
    node: &mut toml::Value,
    parts: &[&str],
    depth: usize,
    value: toml::Value,
) -> std::result::Result<(), String> {
    let above = parts[..depth].join(".");
    match node {
        toml::Value::Table(t) => set_in(t, parts, depth, value),
        toml::Value::Array(a) => {
            let len = a.len();
            let p = parts[depth];
            let i = p
                .parse::<usize>()
                .ok()
                .filter(|i| *i < len)
                .ok_or_else(|| {
                    format!("`{above}` is a list of {len}: `{p}` is not an index below {len}")
                })?;
            if depth + 1 == parts.len() {
                a[i] = value;
                Ok(())
            } else {
                set_value(&mut a[i], parts, depth + 1, value)
            }
        }
        _ => Err(format!("`{above}` is a value, not a section")),
    }
}

/// Reads and checks the surface of a `mesh` body or wall (`key` names it: `body[0]`).
fn load_surface(
    scene: &Path,
    base: &Path,
    body: &Body,
    key: &str,
    notes: &mut Vec<String>,
) -> Result<Option<Mesh>> {
    let Body::Mesh { path: mesh, .. } = body else {
        return Ok(None);
    };
    let full = base.join(mesh);
    let key = format!("{key}.path");
    let value = mesh.clone();
    let m = ooze_mesh::read_mesh_file(&full).map_err(|source| SceneError::MeshRead {
        file: scene.to_path_buf(),
        key: key.clone(),
        value: value.clone(),
        source: Box::new(source),
    })?;
    let fail = |why: String| SceneError::MeshUnusable {
        file: scene.to_path_buf(),
        key: key.clone(),
        value: value.clone(),
        mesh: full.clone(),
        why,
    };
    let t = m.topology();
    if m.triangles.is_empty() {
        return Err(fail("mesh has no triangles".into()));
    }
    if t.boundary_or_nonmanifold_edges > 0 || t.misoriented_edges > 0 {
        return Err(fail(format!(
            "mesh is not closed: {} edges are not shared by exactly two triangles and {} are wound inconsistently, so it has no inside",
            t.boundary_or_nonmanifold_edges,
            t.misoriented_edges
        )));
    }
    // The sampler reads positions and triangles only (it turns the f32 vertices to f64
    // itself); normals as read would go stale when the winding is turned below.
    let mut surface = Mesh {
        normals: Vec::new(),
        ..m
    };
    // A closed mesh wound consistently inward has a negative volume: the particle estimate
    // (and so the memory guard) would see a negative count. Turn it outward.
    let volume = surface.signed_volume();
    if !(volume.is_finite() && volume != 0.0) {
        return Err(fail(format!(
            "the closed mesh encloses volume {volume}: it has no inside"
        )));
    }
    if volume < 0.0 {
        for t in &mut surface.triangles {
            t.swap(1, 2);
        }
        notes.push(format!(
            "{}: {key} = {mesh:?}: {}: the mesh is wound inward (volume {volume:.4e}); turned outward",
            scene.display(),
            full.display()
        ));
    }
    Ok(Some(surface))
}

/// MemAvailable from /proc/meminfo, or 8 GiB where it cannot be read.
pub(crate) fn available_memory_bytes() -> f64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map(|kb| kb * 1024.0)
        .unwrap_or(8.0 * f64::from(1u32 << 30))
}
