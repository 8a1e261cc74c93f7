//! What the simulate stage writes, as jobs for the [`Writer`](crate::writer::Writer)
//! thread: the state is copied on the simulation thread (a snapshot, the checkpoint state,
//! the report), the files are encoded and written atomically on the writer's.

use crate::report::RunReport;
use crate::run_dir::{frame_file_name, RunDir};
use crate::scene::ParticleFormat;
use crate::writer::Job;
use anyhow::{Context, Result};
use ooze_io::{write_atomic, write_frame, FrameMeta, ParticleFrame};
use ooze_sim::Simulation;

/// The current state of `sim` as frame `index`, in each of `formats`; with VTU, the frame
/// is added to `pvd` and the job rewrites `particles.pvd` (every frame so far with its
/// time) after the frame.
pub(crate) fn particle_frame_job(
    dir: &RunDir,
    sim: &Simulation,
    index: u32,
    formats: &[ParticleFormat],
    pvd: &mut Vec<(f64, String)>,
) -> Job {
    let frame = particle_frame(sim, index);
    let vtu_name = formats
        .contains(&ParticleFormat::Vtu)
        .then(|| frame_file_name(index, "vtu"));
    if let Some(name) = &vtu_name {
        pvd.push((frame.meta.time, format!("particles/{name}")));
    }
    let pvd = vtu_name.as_ref().map(|_| pvd.clone());
    let (dir, ply) = (dir.clone(), formats.contains(&ParticleFormat::Ply));
    Box::new(move || write_particle_frame(&dir, &frame, ply, vtu_name, pvd))
}

/// A checkpoint of the current state.
pub(crate) fn checkpoint_job(dir: &RunDir, checkpoint: ooze_io::Checkpoint) -> Job {
    let dir = dir.clone();
    Box::new(move || dir.write_checkpoint(&checkpoint))
}

/// `run.json` as `report` stands now.
pub(crate) fn report_job(dir: &RunDir, report: &RunReport) -> Job {
    let (dir, report) = (dir.clone(), report.clone());
    Box::new(move || dir.write_report(&report))
}

/// The fluid particles of `sim` as frame `index`, in id order.
fn particle_frame(sim: &Simulation, index: u32) -> ParticleFrame {
    let s = sim.snapshot();
    let cfg = sim.config();
    ParticleFrame {
        meta: FrameMeta {
            frame: index,
            time: s.time,
            kernel: cfg.particles.kernel,
            h: sim.h(),
            spacing: sim.spacing() as f32,
            rho0: cfg.material.rho0 as f32,
        },
        positions: s.positions,
        velocities: s.velocities,
        densities: s.densities,
        masses: s.masses,
        strain: s.strain,
        pressure: s.pressure,
        plastic_rate: s.plastic_rate,
    }
}

/// Writes `frame` as PLY (with `ply`) and as the VTU file `vtu_name`, then `pvd` as
/// `particles.pvd`.
fn write_particle_frame(
    dir: &RunDir,
    frame: &ParticleFrame,
    ply: bool,
    vtu_name: Option<String>,
    pvd: Option<Vec<(f64, String)>>,
) -> Result<()> {
    if ply {
        let path = dir.particle_frame(frame.meta.frame);
        write_atomic(&path, |w| write_frame(w, frame))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(name) = vtu_name {
        let path = dir.particles_dir().join(&name);
        write_atomic(&path, |w| ooze_io::write_frame_vtu(w, frame))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(pvd) = pvd {
        let path = dir.particles_pvd_path();
        write_atomic(&path, |w| ooze_io::write_pvd(w, &pvd))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}
