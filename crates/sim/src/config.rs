//! The simulation's parameters, as a scene file's sections hold them. Every field carries
//! its unit; `validate` names the key and the value that are wrong.

use crate::kernel::KernelKind;
use serde::{Deserialize, Serialize};

/// `[material]`: the paper's material parameters (model.md, "Symbols and units").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Rest density rho0 (kg/m^3). Not given by the paper.
    pub rho0: f64,
    /// Numerical sound speed c (m/s), p = c^2 (rho - rho0). Not given by the paper.
    pub sound_speed: f64,
    /// Viscosity coefficient nu (Pa s, dynamic: eq. 4 divides it by rho). Paper: 1.
    #[serde(default)]
    pub nu: f64,
    /// Elastic modulus mu (Pa); elastic stress = mu epsE. Paper: 10 or 100.
    #[serde(default)]
    pub mu: f64,
    /// Plastic flow rate k (1/s). Paper: 1 or 0.2.
    #[serde(default)]
    pub k: f64,
    /// Yield point D on |dev(epsE)| (dimensionless). Not given by the paper.
    #[serde(default, rename = "D")]
    pub yield_strain: f64,
    /// Jump number J of eta (dimensionless). Paper: 10.
    #[serde(default = "default_j", rename = "J")]
    pub jump_number: f64,
    /// Power-law index n of eta (dimensionless, > 0). Paper: 0.5.
    #[serde(default = "default_n", rename = "n")]
    pub power_index: f64,
    /// Viscosity scale eta1 of the dimensional eta (Pa s). 1 reproduces the paper.
    #[serde(default = "one")]
    pub eta1: f64,
    /// Rate scale rate1 of the dimensional eta (1/s). 1 reproduces the paper.
    #[serde(default = "one")]
    pub rate1: f64,
    /// How the viscous term is discretised.
    #[serde(default)]
    pub viscosity_form: ViscosityForm,
}

fn default_j() -> f64 {
    10.0
}
fn default_n() -> f64 {
    0.5
}
fn one() -> f64 {
    1.0
}

/// The discretisation of eq. 14's viscous term (model.md, "The kernel Laplacian").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViscosityForm {
    /// Morris, Fox & Zhu (1997): always dissipative. The default.
    #[default]
    Morris,
    /// The paper's literal `nu sum m_j (u_j - u_i)/(rho_i rho_j) lap W_ij`; injects energy
    /// for pairs closer than h with the cubic spline. For reproduction only.
    Laplacian,
}

/// `[particles]`: the discretisation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Discretisation {
    /// Lattice spacing dx of the initial particles (m) at resolution 1.
    pub spacing: f64,
    /// Smoothing length over spacing, h / dx (the support is 2h).
    #[serde(default = "default_h_ratio")]
    pub smoothing_ratio: f64,
    /// Kernel: `cubic_spline` (paper) or `wendland_c2`.
    #[serde(default)]
    pub kernel: KernelKind,
    /// Particle-count multiplier: the spacing used is `spacing / resolution^(1/3)`, so 10,
    /// 100, 400 give about that many times the particles.
    #[serde(default = "one")]
    pub resolution: f64,
    /// How spheres and mesh bodies are sampled: `conforming` (the default) or `lattice`
    /// ([`Sampling`](crate::Sampling)); boxes and cylinders always take the lattice.
    /// Omitted from the serialised form when `conforming`.
    #[serde(default, skip_serializing_if = "crate::Sampling::is_default")]
    pub sampling: crate::Sampling,
}

fn default_h_ratio() -> f64 {
    1.3
}

impl Discretisation {
    /// The spacing actually used, after the resolution knob (m).
    pub fn effective_spacing(&self) -> f64 {
        self.spacing / self.resolution.cbrt()
    }
    /// The smoothing length h (m).
    pub fn h(&self) -> f64 {
        self.smoothing_ratio * self.effective_spacing()
    }
}

/// `[domain]`: where particles may be, gravity, the floor and the face planes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// Lower corner (m). A particle leaving the domain stops the run with an error.
    pub min: [f64; 3],
    /// Upper corner (m).
    pub max: [f64; 3],
    /// Gravity (m/s^2).
    #[serde(default = "default_gravity")]
    pub gravity: [f64; 3],
    /// The floor, the plane y = 0, that no particle crosses.
    #[serde(default = "yes")]
    pub floor: bool,
    /// Coulomb friction coefficient of the floor and the face planes (dimensionless, >= 0;
    /// 0 = slip).
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Planes on the domain's faces (x and z, and the top) that act as the floor does, same
    /// friction. The scene key is `domain.walls` (kept so that scene files and run.json
    /// read as before); "wall" otherwise means the wall particles of `[[wall]]`.
    #[serde(default, rename = "walls")]
    pub face_planes: bool,
    /// Periodic axes `[x, y, z]`: the domain wraps along them (no face planes there; y periodic
    /// needs `floor = false`). Each periodic extent must hold at least 3 cells of edge 2h.
    #[serde(default)]
    pub periodic: [bool; 3],
}

fn default_gravity() -> [f64; 3] {
    [0.0, -9.81, 0.0]
}
fn yes() -> bool {
    true
}
fn default_friction() -> f64 {
    0.5
}

/// `[time]`: time span, frames and the time step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSettings {
    /// End time (s).
    pub end: f64,
    /// Frames per second of output (1/s); frame 0 is the initial state.
    #[serde(default = "default_fps")]
    pub fps: f64,
    /// Courant factor of the CFL limit, dt <= cfl h / (c_eff + |u|max) (model.md: 0.25).
    #[serde(default = "default_cfl")]
    pub cfl: f64,
    /// Optional upper bound on the adaptive time step (s).
    #[serde(default)]
    pub dt_max: Option<f64>,
    /// Optional fixed time step (s), used instead of the adaptive one.
    #[serde(default)]
    pub dt: Option<f64>,
    /// What a fixed `dt` above the stability limit does: `error` (stop before the run,
    /// naming the limit) or `adapt` (take the adaptive step instead).
    #[serde(default)]
    pub on_unstable_dt: UnstableDt,
}

fn default_fps() -> f64 {
    30.0
}
fn default_cfl() -> f64 {
    0.25
}

/// See [`TimeSettings::on_unstable_dt`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UnstableDt {
    #[default]
    Error,
    Adapt,
}

/// `solver.pressure`: how the pressure is found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PressureSolver {
    /// The paper's equation of state p = c^2 (rho - rho0), dt tied to the sound speed.
    #[default]
    WeaklyCompressible,
    /// Bender & Koschier's divergence-free SPH (DFSPH): a constant-density and a
    /// divergence-free solve per step; dt free of the sound speed (`crate::simulation::dfsph`).
    DivergenceFree,
}

impl PressureSolver {
    /// The scene-file spelling.
    pub fn name(self) -> &'static str {
        match self {
            PressureSolver::WeaklyCompressible => "weakly_compressible",
            PressureSolver::DivergenceFree => "divergence_free",
        }
    }
}

/// `[solver]`: the pressure solver and, for DFSPH, its tolerances.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Solver {
    #[serde(default)]
    pub pressure: PressureSolver,
    /// DFSPH: the constant-density solve stops when the mean |rho*_i - rho_i(0)| / rho0 (the
    /// predicted density against each particle's initial summation density) is below this
    /// (dimensionless).
    #[serde(default = "default_tolerance")]
    pub density_tolerance: f64,
    /// DFSPH: the divergence-free solve stops when the mean dt |D rho/Dt| / rho0
    /// (the compression the velocity would cause in one step) is below this.
    #[serde(default = "default_tolerance")]
    pub divergence_tolerance: f64,
    /// DFSPH: at most this many Jacobi iterations per solve; a solve that stops here is a
    /// warning in run.json.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: u32,
}

fn default_tolerance() -> f64 {
    1e-3
}
fn default_max_iterations() -> u32 {
    100
}

impl Default for Solver {
    fn default() -> Solver {
        Solver {
            pressure: PressureSolver::default(),
            density_tolerance: default_tolerance(),
            divergence_tolerance: default_tolerance(),
            max_iterations: default_max_iterations(),
        }
    }
}

/// Everything the solver needs besides the initial particles.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    pub material: Material,
    pub particles: Discretisation,
    pub domain: Domain,
    pub time: TimeSettings,
    #[serde(default)]
    pub solver: Solver,
}

/// A parameter that is out of range: the scene key, its value, and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{key} = {value}: {reason}")]
pub struct ConfigError {
    pub key: String,
    pub value: String,
    pub reason: String,
}

impl ConfigError {
    pub fn new(
        key: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        ConfigError {
            key: key.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

fn positive(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(key, v, "must be positive and finite"))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(
            key,
            v,
            "must be zero or positive, and finite",
        ))
    }
}

fn finite3(key: &str, v: [f64; 3]) -> Result<(), ConfigError> {
    if v.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("{v:?}"), "must be finite"))
    }
}

/// The cells of edge 2h along a periodic axis from `min` to `max`, as the neighbour grid
/// computes them (`Grid::with_periodic`: f32 corners and cell, `floor(extent / cell)`).
pub(crate) fn periodic_cells(min: f64, max: f64, h: f64) -> usize {
    let extent = max as crate::Real - min as crate::Real;
    let cell = 2.0 * h as crate::Real;
    ((extent / cell).floor() as usize).max(1)
}

impl SimConfig {
    /// Checks every parameter; the error names the first bad key and its value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.material.validate()?;
        self.particles.validate()?;
        self.domain.validate(self.particles.h())?;
        self.time.validate()?;
        self.solver.validate()
    }
}

impl Material {
    /// `[material]`'s ranges.
    fn validate(&self) -> Result<(), ConfigError> {
        positive("material.rho0", self.rho0)?;
        positive("material.sound_speed", self.sound_speed)?;
        non_negative("material.nu", self.nu)?;
        non_negative("material.mu", self.mu)?;
        non_negative("material.k", self.k)?;
        non_negative("material.D", self.yield_strain)?;
        non_negative("material.J", self.jump_number)?;
        positive("material.n", self.power_index)?;
        positive("material.eta1", self.eta1)?;
        positive("material.rate1", self.rate1)
    }
}

impl Discretisation {
    /// `[particles]`'s ranges.
    fn validate(&self) -> Result<(), ConfigError> {
        positive("particles.spacing", self.spacing)?;
        positive("particles.smoothing_ratio", self.smoothing_ratio)?;
        positive("particles.resolution", self.resolution)
    }
}

impl Domain {
    /// `[domain]`: finite corners and gravity, a box with volume, a floor inside it and
    /// not along a periodic y, and each periodic extent at least 3 kernel supports (`h`
    /// the smoothing length).
    fn validate(&self, h: f64) -> Result<(), ConfigError> {
        finite3("domain.min", self.min)?;
        finite3("domain.max", self.max)?;
        finite3("domain.gravity", self.gravity)?;
        non_negative("domain.friction", self.friction)?;
        for a in 0..3 {
            if self.max[a] <= self.min[a] {
                return Err(ConfigError::new(
                    "domain.max",
                    format!("{:?}", self.max),
                    "must exceed domain.min on every axis",
                ));
            }
        }
        if self.floor && self.periodic[1] {
            return Err(ConfigError::new(
                "domain.periodic",
                format!("{:?}", self.periodic),
                "y cannot be periodic with a floor (set domain.floor = false)",
            ));
        }
        for a in 0..3 {
            // Counted exactly as the grid counts them (neighbors.rs: f32 extent and cell,
            // floor): an extent of exactly 3 x 2h can round to 2.9999998 cells there.
            if self.periodic[a] && periodic_cells(self.min[a], self.max[a], h) < 3 {
                return Err(ConfigError::new(
                    "domain.periodic",
                    format!("{:?}", self.periodic),
                    format!("axis {a} is {:.4} m long: a periodic extent needs at least 3 kernel supports (3 x 2h = {:.4} m)", self.max[a] - self.min[a], 6.0 * h),
                ));
            }
        }
        if self.floor && !(self.min[1] <= 0.0 && self.max[1] > 0.0) {
            return Err(ConfigError::new(
                "domain.min",
                format!("{:?}", self.min),
                "with a floor, the domain must contain y = 0",
            ));
        }
        Ok(())
    }
}

impl TimeSettings {
    /// `[time]`'s ranges.
    fn validate(&self) -> Result<(), ConfigError> {
        positive("time.end", self.end)?;
        positive("time.fps", self.fps)?;
        positive("time.cfl", self.cfl)?;
        if self.cfl > 1.0 {
            return Err(ConfigError::new(
                "time.cfl",
                self.cfl,
                "must be at most 1 (0.25 is the stable default)",
            ));
        }
        if let Some(v) = self.dt_max {
            positive("time.dt_max", v)?;
        }
        if let Some(v) = self.dt {
            positive("time.dt", v)?;
        }
        Ok(())
    }
}

impl Solver {
    /// `[solver]`'s ranges.
    fn validate(&self) -> Result<(), ConfigError> {
        positive("solver.density_tolerance", self.density_tolerance)?;
        positive("solver.divergence_tolerance", self.divergence_tolerance)?;
        if self.max_iterations < 2 {
            return Err(ConfigError::new(
                "solver.max_iterations",
                self.max_iterations,
                "must be at least 2 (the density solve takes two iterations at least)",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbors::Grid;
    use glam::Vec3A;

    /// Issue 15: a periodic extent of exactly 3 x 2h passed the f64 check and tripped the
    /// grid's f32 assert. Now both count the same cells: the config refuses what the grid
    /// would, and whatever the config accepts builds a grid.
    #[test]
    fn the_periodic_check_counts_cells_as_the_grid_does() {
        let mut found = 0;
        for i in 1..2000 {
            let h = 0.01 + 0.000137 * i as f64;
            let min = -0.3 * i as f64 / 1000.0;
            let max = min + 6.0 * h;
            let cells = periodic_cells(min, max, h);
            // The old check, in f64.
            if (max - min) / (2.0 * h) >= 3.0 && cells < 3 {
                found += 1;
            }
            if cells < 3 {
                continue;
            }
            let (lo, hi) = (
                Vec3A::new(min as f32, 0.0, 0.0),
                Vec3A::new(max as f32, 1.0, 1.0),
            );
            let grid = Grid::with_periodic(lo, hi, 2.0 * h as f32, 1, [true, false, false]);
            assert_eq!(grid.dims()[0], cells);
        }
        // Extents of 3 x 2h that the f64 check passed and the grid's f32 count put below 3
        // cells (the panic found by the audit) are among the cases.
        assert!(
            found > 0,
            "no extent of 3 x 2h the old check passed rounds below 3 cells"
        );
    }
}
