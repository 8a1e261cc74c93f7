//! Checkpoint files: the whole simulation state ([`ooze_sim::State`]) with the scene it
//! belongs to, binary little-endian, written atomically (issue 15).
//!
//! Layout: the magic `OOZECKP3`; a u32 length and that many bytes of UTF-8 JSON, the scene
//! as parsed (for naming changed keys on resume); a u32 length and the scene's hash (hex);
//! u32 frame (the last frame written before the checkpoint); the state's scalars as raw
//! f64/u64 bits (time, step, max speed, max acceleration, eta present); the dt statistics
//! (steps, min, max, sum, then a u32 count of (u8 bound, u64 steps)); then every particle
//! array as a u64 element count and its raw f32/u32 values; a u32 length and DFSPH's
//! statistics ([`SolverState::to_bytes`]; length 0 without DFSPH); the positions of the
//! last sort (the Verlet skin's reference, [`State::reference`]) as one array (count 0
//! where every step sorts). Files with the magic `OOZECKP2` end before the reference and
//! read as a state without one; files with `OOZECKP1` end after the particle arrays and
//! read as a state without solver statistics either. Floats are stored as bits, so
//! a state read back is the state written, exactly.

use glam::Vec3A;
use ooze_sim::Particles;
use ooze_sim::{DtLimit, DtStats, SolverState, State};
use ooze_sim::{Sym3, Sym3A};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"OOZECKP3";
/// The layout before the reference positions (read as a state without them).
const MAGIC_2: &[u8; 8] = b"OOZECKP2";
/// The layout before the solver's section (read as a state without one).
const MAGIC_1: &[u8; 8] = b"OOZECKP1";
/// The most elements one array may claim (2^32: more particles than any run holds), so a
/// corrupt count is refused before it is allocated.
const MAX_ELEMENTS: u64 = 1 << 32;

/// A checkpoint: the state after `frame`, and the scene it was simulated from.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// The scene as parsed (JSON), with the overrides of the run applied.
    pub scene_json: String,
    /// Hash of `scene_json` (hex), compared on resume.
    pub scene_hash: String,
    /// The last frame written before this state.
    pub frame: u32,
    pub state: State,
}

/// Why a checkpoint could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// `source` is not repeated in the message: printing the chain shows it once.
    #[error("{path}: cannot read")]
    Io { path: PathBuf, source: io::Error },
    #[error("{path}: not an ooze checkpoint (bad magic)")]
    Magic { path: PathBuf },
    #[error("{path}: corrupt checkpoint: {message}")]
    Corrupt { path: PathBuf, message: String },
}

const LIMITS: [DtLimit; 7] = [
    DtLimit::Cfl,
    DtLimit::Viscous,
    DtLimit::Force,
    DtLimit::Plastic,
    DtLimit::Cap,
    DtLimit::Fixed,
    DtLimit::Frame,
];

/// A 64-bit FNV-1a hash of `text`, as 16 hex digits (stable across builds and platforms).
pub fn scene_hash(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn put_f32s<W: Write>(w: &mut W, v: impl ExactSizeIterator<Item = f32>) -> io::Result<()> {
    w.write_all(&(v.len() as u64).to_le_bytes())?;
    for x in v {
        w.write_all(&x.to_bits().to_le_bytes())?;
    }
    Ok(())
}

fn vec3s(v: &[Vec3A]) -> Vec<f32> {
    v.iter().flat_map(|x| x.to_array()).collect()
}
fn sym3s(v: &[Sym3]) -> Vec<f32> {
    v.iter()
        .flat_map(|s| [s.xx, s.yy, s.zz, s.xy, s.xz, s.yz])
        .collect()
}
fn sym3as(v: &[Sym3A]) -> Vec<f32> {
    v.iter()
        .flat_map(|s| s.diag.to_array().into_iter().chain(s.off.to_array()))
        .collect()
}

/// Writes `c` (see the module doc for the layout).
pub fn write_checkpoint<W: Write>(w: &mut W, c: &Checkpoint) -> io::Result<()> {
    w.write_all(MAGIC)?;
    for text in [&c.scene_json, &c.scene_hash] {
        w.write_all(&(text.len() as u32).to_le_bytes())?;
        w.write_all(text.as_bytes())?;
    }
    w.write_all(&c.frame.to_le_bytes())?;
    let s = &c.state;
    w.write_all(&s.time.to_bits().to_le_bytes())?;
    w.write_all(&s.step.to_le_bytes())?;
    for v in [s.max_speed, s.max_accel, s.eta_present] {
        w.write_all(&v.to_bits().to_le_bytes())?;
    }
    let d = &s.dt_stats;
    w.write_all(&d.steps.to_le_bytes())?;
    for v in [d.min, d.max, d.sum] {
        w.write_all(&v.to_bits().to_le_bytes())?;
    }
    w.write_all(&(d.limited_by.len() as u32).to_le_bytes())?;
    for (l, n) in &d.limited_by {
        let code = LIMITS.iter().position(|x| x == l).unwrap_or(0) as u8;
        w.write_all(&[code])?;
        w.write_all(&n.to_le_bytes())?;
    }
    let p = &s.particles;
    w.write_all(&(p.id.len() as u64).to_le_bytes())?;
    for id in &p.id {
        w.write_all(&id.to_le_bytes())?;
    }
    for v in [&p.x, &p.u, &p.a] {
        put_f32s(w, vec3s(v).into_iter())?;
    }
    for v in [&p.mass, &p.rho, &p.drho, &p.p_over_rho2] {
        put_f32s(w, v.iter().copied())?;
    }
    for v in [&p.eps_e, &p.strain_rate, &p.plastic_rate] {
        put_f32s(w, sym3s(v).into_iter())?;
    }
    put_f32s(w, sym3as(&p.stress_over_rho2).into_iter())?;
    let solver = s.solver.as_ref().map_or(Vec::new(), |s| s.to_bytes());
    w.write_all(&(solver.len() as u32).to_le_bytes())?;
    w.write_all(&solver)?;
    put_f32s(w, vec3s(&s.reference).into_iter())?;
    Ok(())
}

struct In<'a, R: Read> {
    r: &'a mut R,
    path: &'a Path,
}

impl<R: Read> In<'_, R> {
    fn corrupt(&self, message: impl Into<String>) -> CheckpointError {
        CheckpointError::Corrupt {
            path: self.path.to_path_buf(),
            message: message.into(),
        }
    }
    fn bytes<const N: usize>(&mut self) -> Result<[u8; N], CheckpointError> {
        let mut b = [0u8; N];
        self.r.read_exact(&mut b).map_err(|e| {
            if e.kind() == io::ErrorKind::UnexpectedEof {
                self.corrupt("truncated")
            } else {
                CheckpointError::Io {
                    path: self.path.to_path_buf(),
                    source: e,
                }
            }
        })?;
        Ok(b)
    }
    fn u32(&mut self) -> Result<u32, CheckpointError> {
        Ok(u32::from_le_bytes(self.bytes()?))
    }
    fn u64(&mut self) -> Result<u64, CheckpointError> {
        Ok(u64::from_le_bytes(self.bytes()?))
    }
    fn f64(&mut self) -> Result<f64, CheckpointError> {
        Ok(f64::from_bits(self.u64()?))
    }
    fn text(&mut self, limit: u32) -> Result<String, CheckpointError> {
        let n = self.u32()?;
        if n > limit {
            return Err(self.corrupt(format!("a text of {n} bytes")));
        }
        let mut b = vec![0u8; n as usize];
        self.r
            .read_exact(&mut b)
            .map_err(|_| self.corrupt("truncated"))?;
        String::from_utf8(b).map_err(|_| self.corrupt("text is not UTF-8"))
    }
    fn count(&mut self, per: u64) -> Result<usize, CheckpointError> {
        let n = self.u64()?;
        if n > MAX_ELEMENTS * per || n % per != 0 {
            return Err(self.corrupt(format!("an array of {n} values")));
        }
        Ok(n as usize)
    }
    fn f32s(&mut self, per: u64) -> Result<Vec<f32>, CheckpointError> {
        let n = self.count(per)?;
        let mut out = Vec::new();
        // Read in chunks, so a count the file cannot back fails before it is allocated.
        let mut buf = vec![0u8; 4 * 4096];
        let mut left = n;
        while left > 0 {
            let k = left.min(4096);
            self.r
                .read_exact(&mut buf[..4 * k])
                .map_err(|_| self.corrupt("truncated"))?;
            out.extend(
                buf[..4 * k]
                    .chunks_exact(4)
                    .map(|c| f32::from_bits(u32::from_le_bytes(c.try_into().unwrap()))),
            );
            left -= k;
        }
        Ok(out)
    }

    /// The time-step statistics: steps, min, max, sum and the steps each bound set.
    fn dt_stats(&mut self) -> Result<DtStats, CheckpointError> {
        let mut dt_stats = DtStats {
            steps: self.u64()?,
            min: self.f64()?,
            max: self.f64()?,
            sum: self.f64()?,
            ..Default::default()
        };
        let bounds = self.u32()?;
        if bounds as usize > LIMITS.len() {
            return Err(self.corrupt(format!("{bounds} dt bounds")));
        }
        for _ in 0..bounds {
            let [code] = self.bytes::<1>()?;
            let l = *LIMITS
                .get(code as usize)
                .ok_or_else(|| self.corrupt(format!("dt bound code {code}")))?;
            dt_stats.limited_by.insert(l, self.u64()?);
        }
        Ok(dt_stats)
    }

    /// The particle count, then each field as one array, in the order they are written.
    fn particles(&mut self) -> Result<Particles, CheckpointError> {
        let n = self.count(1)?;
        let mut id = Vec::new();
        for _ in 0..n {
            id.push(self.u32()?);
        }
        let v3 = |v: Vec<f32>| -> Vec<Vec3A> { v.chunks_exact(3).map(Vec3A::from_slice).collect() };
        let s3 = |v: Vec<f32>| -> Vec<Sym3> {
            v.chunks_exact(6)
                .map(|c| Sym3 {
                    xx: c[0],
                    yy: c[1],
                    zz: c[2],
                    xy: c[3],
                    xz: c[4],
                    yz: c[5],
                })
                .collect()
        };
        Ok(Particles {
            id,
            x: v3(self.f32s(3)?),
            u: v3(self.f32s(3)?),
            a: v3(self.f32s(3)?),
            mass: self.f32s(1)?,
            rho: self.f32s(1)?,
            drho: self.f32s(1)?,
            p_over_rho2: self.f32s(1)?,
            eps_e: s3(self.f32s(6)?),
            strain_rate: s3(self.f32s(6)?),
            plastic_rate: s3(self.f32s(6)?),
            stress_over_rho2: self
                .f32s(6)?
                .chunks_exact(6)
                .map(|c| Sym3A {
                    diag: Vec3A::from_slice(&c[..3]),
                    off: Vec3A::from_slice(&c[3..]),
                })
                .collect(),
        })
    }
}

/// Reads a checkpoint written by [`write_checkpoint`]; `path` names the source in errors.
pub fn read_checkpoint<R: Read>(r: &mut R, path: &Path) -> Result<Checkpoint, CheckpointError> {
    let mut i = In { r, path };
    let magic = i.bytes::<8>()?;
    let version_1 = &magic == MAGIC_1;
    let version_2 = &magic == MAGIC_2;
    if &magic != MAGIC && !version_1 && !version_2 {
        return Err(CheckpointError::Magic {
            path: path.to_path_buf(),
        });
    }
    let scene_json = i.text(64 << 20)?;
    let scene_hash = i.text(64)?;
    let frame = i.u32()?;
    let time = i.f64()?;
    let step = i.u64()?;
    let (max_speed, max_accel, eta_present) = (i.f64()?, i.f64()?, i.f64()?);
    let dt_stats = i.dt_stats()?;
    let particles = i.particles()?;
    let solver = if version_1 {
        None
    } else {
        read_solver(&mut i)?
    };
    let reference = if version_1 || version_2 {
        Vec::new()
    } else {
        i.f32s(3)?.chunks_exact(3).map(Vec3A::from_slice).collect()
    };
    let mut rest = [0u8; 1];
    if i.r.read(&mut rest).unwrap_or(0) != 0 {
        return Err(i.corrupt("trailing bytes"));
    }
    Ok(Checkpoint {
        scene_json,
        scene_hash,
        frame,
        state: State {
            time,
            step,
            max_speed,
            max_accel,
            eta_present,
            dt_stats,
            particles,
            solver,
            reference,
        },
    })
}

/// The DFSPH section: a u32 length (0: none) and [`SolverState::to_bytes`].
fn read_solver<R: Read>(i: &mut In<R>) -> Result<Option<SolverState>, CheckpointError> {
    let len = i.u32()?;
    if len == 0 {
        return Ok(None);
    }
    if len > 1 << 30 {
        return Err(i.corrupt(format!("solver section of {len} bytes")));
    }
    let mut bytes = vec![0u8; len as usize];
    i.r.read_exact(&mut bytes).map_err(|e| {
        if e.kind() == io::ErrorKind::UnexpectedEof {
            i.corrupt("truncated")
        } else {
            CheckpointError::Io {
                path: i.path.to_path_buf(),
                source: e,
            }
        }
    })?;
    SolverState::from_bytes(&bytes)
        .map(Some)
        .map_err(|e| i.corrupt(e.to_string()))
}

/// Reads the checkpoint at `path`.
pub fn read_checkpoint_file(path: &Path) -> Result<Checkpoint, CheckpointError> {
    let file = std::fs::File::open(path).map_err(|source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_checkpoint(&mut io::BufReader::new(file), path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ooze_sim::Terms;
    use ooze_sim::{SolverFrame, SolverWarning};

    fn sample() -> Checkpoint {
        let terms = Terms {
            elastic: true,
            plastic: true,
            viscous: true,
        };
        let mut p = Particles::with_terms(5, terms);
        for i in 0..5 {
            let f = |k: usize| (i * 11 + k) as f32 * 0.37 - 2.0;
            p.id[i] = (4 - i) as u32;
            p.x[i] = Vec3A::new(f(0), f(1), f(2));
            p.u[i] = Vec3A::new(f(3), -0.0, f(5));
            p.a[i] = Vec3A::new(f(6), f(7), f32::MIN_POSITIVE);
            p.mass[i] = f(8);
            p.rho[i] = f(9);
            p.drho[i] = f(10);
            p.eps_e[i] = Sym3 {
                xx: f(1),
                yy: f(2),
                zz: f(3),
                xy: f(4),
                xz: f(5),
                yz: 1e-30,
            };
            p.plastic_rate[i] = Sym3::diagonal(f(6));
            p.strain_rate[i] = Sym3::diagonal(f(7));
            p.stress_over_rho2[i] = Sym3A {
                diag: Vec3A::splat(f(8)),
                off: Vec3A::splat(f(9)),
            };
        }
        let mut dt_stats = DtStats {
            steps: 12,
            min: 1e-4,
            max: 3.3e-3,
            sum: 0.1 + 0.2,
            ..Default::default()
        };
        dt_stats.limited_by.insert(DtLimit::Cfl, 10);
        dt_stats.limited_by.insert(DtLimit::Frame, 2);
        Checkpoint {
            scene_json: "{\"a\":1}".into(),
            scene_hash: scene_hash("{\"a\":1}"),
            frame: 7,
            state: State {
                time: 1.0 / 3.0,
                step: 12,
                max_speed: 0.1,
                max_accel: 9.81,
                eta_present: 11.47,
                dt_stats,
                particles: p,
                solver: Some(ooze_sim::SolverState {
                    frame: SolverFrame {
                        steps: 3,
                        dt_min: 2.7e-3,
                        dt_max: 1.0 / 3.0,
                        density_iterations: 6,
                        density_iterations_max: 2,
                        ..Default::default()
                    },
                    total: SolverFrame {
                        steps: 12,
                        density_error: 8.7e-4,
                        divergence_error: 0.1 + 0.2,
                        ..Default::default()
                    },
                    warnings: vec![SolverWarning {
                        step: 5,
                        time: 0.1,
                        solve: "divergence".into(),
                        iterations: 100,
                        error: 2e-3,
                        tolerance: 1e-3,
                    }],
                }),
                reference: (0..5).map(|i| Vec3A::new(i as f32, -0.0, 1e-30)).collect(),
            },
        }
    }

    #[test]
    fn round_trip_is_exact() {
        let c = sample();
        let mut buf = Vec::new();
        write_checkpoint(&mut buf, &c).unwrap();
        let back = read_checkpoint(&mut &buf[..], Path::new("c.bin")).unwrap();
        assert_eq!(back, c);
        assert_eq!(back.state.particles.u[0].y.to_bits(), (-0.0f32).to_bits());
        // Every truncation is an error naming the file, never a panic.
        for cut in 0..buf.len() {
            let err = read_checkpoint(&mut &buf[..cut], Path::new("c.bin")).unwrap_err();
            assert!(err.to_string().contains("c.bin"), "{err}");
        }
    }

    #[test]
    fn fnv_hash_matches_the_published_vectors() {
        // FNV-1a 64 test vectors (Fowler, Noll, Vo: draft-eastlake-fnv).
        assert_eq!(scene_hash(""), "cbf29ce484222325");
        assert_eq!(scene_hash("a"), "af63dc4c8601ec8c");
        assert_eq!(scene_hash("foobar"), "85944171f73967e8");
    }
}
