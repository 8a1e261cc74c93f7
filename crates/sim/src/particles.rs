//! The particle state, as a struct of arrays. Arrays a scene does not need stay empty
//! (no elastic strain when mu = 0, no plastic rate when k = 0).

use crate::neighbors::apply_permutation;
use crate::tensor::{Sym3, Sym3A};
use crate::Real;
use glam::Vec3A;

/// Which of the paper's terms a scene needs (a term whose coefficient is zero costs
/// nothing: it is neither stored nor computed).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Terms {
    /// mu > 0: elastic strain epsE is stored and integrated (eqs. 7-10).
    pub elastic: bool,
    /// mu > 0 and k > 0: plastic rate and viscoplastic stress (eqs. 11-13). With mu = 0
    /// there is no elastic strain to yield, so no plastic flow either.
    pub plastic: bool,
    /// nu > 0: the viscous term of eq. 14.
    pub viscous: bool,
}

/// Struct-of-arrays particle storage, kept sorted by grid cell.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Particles {
    /// Original index of each particle (the order of the initial set and of output).
    pub id: Vec<u32>,
    pub x: Vec<Vec3A>,
    pub u: Vec<Vec3A>,
    /// Acceleration du/dt of the last evaluation.
    pub a: Vec<Vec3A>,
    pub mass: Vec<Real>,
    pub rho: Vec<Real>,
    /// d rho / dt of the last pass 1 (eq. 3).
    pub drho: Vec<Real>,
    /// p / rho^2, for the pressure-only momentum sum (no elasticity).
    pub p_over_rho2: Vec<Real>,
    /// Elastic strain epsE (eq. 7). Empty unless elastic.
    pub eps_e: Vec<Sym3>,
    /// Total strain rate sym(grad u) of the last pass 1 (eqs. 8-9). Empty unless elastic.
    pub strain_rate: Vec<Sym3>,
    /// Plastic strain rate (eq. 11) at the current epsE. Empty unless plastic.
    pub plastic_rate: Vec<Sym3>,
    /// The whole stress over rho^2, (-p I + mu epsE + epsP) / rho^2, for the fused
    /// momentum sum (eq. 14). Empty unless elastic.
    pub stress_over_rho2: Vec<Sym3A>,
}

/// Scratch buffers for reordering, one per element type, allocated once.
#[derive(Clone, Debug, Default)]
pub(crate) struct Scratch {
    v: Vec<Vec3A>,
    s: Vec<Real>,
    t: Vec<Sym3>,
    i: Vec<u32>,
}

impl Particles {
    /// `n` particles at rest at the origin, with storage for `terms`.
    pub fn with_terms(n: usize, terms: Terms) -> Particles {
        let sym = |on: bool| if on { vec![Sym3::ZERO; n] } else { Vec::new() };
        Particles {
            id: (0..n as u32).collect(),
            x: vec![Vec3A::ZERO; n],
            u: vec![Vec3A::ZERO; n],
            a: vec![Vec3A::ZERO; n],
            mass: vec![0.0; n],
            rho: vec![0.0; n],
            drho: vec![0.0; n],
            p_over_rho2: if terms.elastic {
                Vec::new()
            } else {
                vec![0.0; n]
            },
            eps_e: sym(terms.elastic),
            strain_rate: sym(terms.elastic),
            plastic_rate: sym(terms.plastic),
            stress_over_rho2: if terms.elastic {
                vec![Sym3A::ZERO; n]
            } else {
                Vec::new()
            },
        }
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Bytes of particle state per particle for `terms` (arrays above plus scratch).
    pub(crate) fn bytes_per_particle(terms: Terms) -> usize {
        let v = std::mem::size_of::<Vec3A>();
        let t = std::mem::size_of::<Sym3>();
        let mut b = 4 + 3 * v + 3 * 4 + v + 4 + 4;
        if terms.elastic {
            b += 3 * t + std::mem::size_of::<Sym3A>();
        } else {
            b += 4;
        }
        if terms.plastic {
            b += t;
        }
        b
    }

    /// Reorders the state carried between steps by `perm` (sorted slot k <- old perm[k]).
    /// Rates and derived stresses are recomputed after sorting and are not moved.
    pub(crate) fn permute(&mut self, perm: &[u32], scratch: &mut Scratch) {
        apply_permutation(&mut self.id, &mut scratch.i, perm);
        apply_permutation(&mut self.x, &mut scratch.v, perm);
        apply_permutation(&mut self.u, &mut scratch.v, perm);
        apply_permutation(&mut self.mass, &mut scratch.s, perm);
        apply_permutation(&mut self.rho, &mut scratch.s, perm);
        apply_permutation(&mut self.eps_e, &mut scratch.t, perm);
        apply_permutation(&mut self.plastic_rate, &mut scratch.t, perm);
    }
}
