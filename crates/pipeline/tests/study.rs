//! `ooze study` end to end on a tiny scene (about 100 particles, 0.1 s), the Pareto front on
//! hand-made points, scene-key overrides, and the errors that come before anything runs.

use ooze_pipeline::{
    finest_value, knob_combinations, pareto_front, parse_knob, StudyOutcome, StudySettings,
    MAX_STUDY_RUNS, STUDY_CSV_COLUMNS,
};
use ooze_pipeline::{parse_value, Scene};
use ooze_pipeline::{NoProgress, Quality, RunDir};
use std::path::{Path, PathBuf};

const TINY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/tiny_drop.toml");

struct Dir(PathBuf);
impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn scratch(name: &str) -> Dir {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("study_{name}"));
    let _ = std::fs::remove_dir_all(&d);
    Dir(d)
}

fn args(vary: &[&str], out: &Path) -> StudySettings {
    StudySettings {
        scene: PathBuf::from(TINY),
        vary: vary.iter().map(|s| s.to_string()).collect(),
        out: Some(out.to_path_buf()),
        threads: Some(1),
        ..StudySettings::default()
    }
}

fn study(settings: &StudySettings) -> anyhow::Result<StudyOutcome> {
    ooze_pipeline::study(settings, &NoProgress)
}

#[test]
fn tiny_two_by_two_study_writes_csv_table_and_plot() {
    let dir = scratch("tiny");
    let a = args(
        &[
            "particles.resolution=0.5,1",
            "particles.kernel=cubic_spline,wendland_c2",
        ],
        &dir.0,
    );
    let out = study(&a).expect("the study runs");
    // The default reference is the finest resolution and the first kernel: one of the four.
    assert_eq!(out.rows.len(), 4);
    let reference: Vec<_> = out.rows.iter().filter(|r| r.is_reference).collect();
    assert_eq!(reference.len(), 1);
    assert_eq!(
        reference[0].label,
        "resolution=1 kernel=cubic_spline (reference)"
    );

    // The reference has zero error against itself (distances up to rounding in the
    // point-triangle distance; the height and energy exactly).
    let r = reference[0];
    assert!(r.hausdorff < 1e-9, "reference Hausdorff {}", r.hausdorff);
    assert!(r.mean_distance < 1e-9, "reference mean {}", r.mean_distance);
    assert_eq!(r.height_error, 0.0);
    assert_eq!(r.energy_distance, 0.0);
    // And the coarser runs do not: the measure sees the resolution.
    for row in out.rows.iter().filter(|r| !r.is_reference) {
        assert!(
            row.hausdorff > 1e-4,
            "{}: Hausdorff {}",
            row.label,
            row.hausdorff
        );
    }

    // CSV: a header of `run`, the two keys and the stated columns; every number finite.
    let csv = std::fs::read_to_string(dir.0.join("study.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let mut want = vec!["run", "particles.resolution", "particles.kernel"];
    want.extend(STUDY_CSV_COLUMNS);
    assert_eq!(header, want);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 4);
    for row in &rows {
        assert_eq!(row.len(), header.len());
        for (name, cell) in header.iter().zip(row) {
            if matches!(
                *name,
                "run"
                    | "particles.kernel"
                    | "reference"
                    | "pareto"
                    | "failed"
                    | "sim_reused_from"
                    | "run_dir"
            ) {
                continue;
            }
            let v: f64 = cell
                .parse()
                .unwrap_or_else(|_| panic!("{name} = {cell:?} is not a number"));
            assert!(v.is_finite(), "{name} = {v}");
        }
    }
    assert!(rows
        .iter()
        .any(|r| r[header.iter().position(|h| *h == "pareto").unwrap()] == "true"));

    // Table and plot.
    let md = std::fs::read_to_string(dir.0.join("study.md")).unwrap();
    assert!(md.contains("| run | particles.resolution | particles.kernel |"));
    assert_eq!(md.lines().filter(|l| l.starts_with("| run_")).count(), 4);
    let svg = std::fs::read_to_string(dir.0.join("study.svg")).unwrap();
    assert!(svg.starts_with("<svg"), "not an SVG");
    assert!(svg.contains("Pareto front"));
    let png = image::open(dir.0.join("study.png")).expect("a PNG");
    assert_eq!((png.width(), png.height()), ooze_pipeline::PLOT_SIZE);
    // Each run is a normal run directory with its final mesh.
    for row in &out.rows {
        assert!(row.run_dir.join("run.json").is_file());
        assert!(row
            .run_dir
            .join(format!("meshes/frame_{:04}.ply", row.frames - 1))
            .is_file());
    }
}

#[test]
fn pareto_front_on_hand_made_points() {
    // (cost, error), both minimised.
    let pts = [
        (1.0, 10.0),     // cheapest: on
        (2.0, 5.0),      // on
        (3.0, 7.0),      // dominated by (2, 5)
        (4.0, 1.0),      // on
        (2.0, 5.0),      // a tie with an "on" point: on as well
        (5.0, 1.0),      // same error as (4, 1), dearer: off
        (f64::NAN, 0.0), // not a measurement: off
        (0.5, 20.0),     // cheapest of all: on
        (6.0, 0.5),      // most accurate: on
        (6.0, 0.7),      // same cost, worse: off
    ];
    let want = [
        true, true, false, true, true, false, false, true, true, false,
    ];
    assert_eq!(pareto_front(&pts), want);
    assert_eq!(pareto_front(&[]), Vec::<bool>::new());
    assert_eq!(pareto_front(&[(1.0, 1.0)]), vec![true]);
}

#[test]
fn knobs_combinations_and_default_reference() {
    let k = parse_knob("particles.resolution=0.5,1,2").unwrap();
    assert_eq!(k.values.len(), 3);
    assert_eq!(finest_value(&k), toml::Value::Integer(2));
    let c = parse_knob("time.cfl=0.1,0.25").unwrap();
    assert_eq!(finest_value(&c), toml::Value::Float(0.1));
    let m = parse_knob("domain.min=[-4, 0, -4],[-5, 0, -5]").unwrap();
    assert_eq!(m.values.len(), 2);
    let kern = parse_knob("particles.kernel=wendland_c2,cubic_spline").unwrap();
    assert_eq!(
        finest_value(&kern),
        toml::Value::String("wendland_c2".into())
    );
    assert_eq!(knob_combinations(&[k.clone(), c.clone(), kern]).len(), 12);
    assert!(parse_knob("particles.resolution=1,1")
        .unwrap_err()
        .to_string()
        .contains("listed twice"));
    assert!(parse_knob("particles.resolution").is_err());
}

fn no_output(err: anyhow::Error, out: &Path, must: &[&str]) {
    let msg = format!("{err:#}");
    for m in must {
        assert!(msg.contains(m), "error {msg:?} should name {m:?}");
    }
    assert!(
        !out.exists(),
        "{} was created before the error",
        out.display()
    );
}

#[test]
fn unknown_key_is_an_error_before_anything_runs() {
    let dir = scratch("unknown");
    let e = study(&args(&["material.viscosity=1,2"], &dir.0)).unwrap_err();
    no_output(e, &dir.0, &["material.viscosity", "unknown field"]);
    let e = study(&args(&["solver.order=1,2"], &dir.0)).unwrap_err();
    no_output(e, &dir.0, &["solver.order"]);
    let e = study(&args(&["particles.spacing.x=1,2"], &dir.0)).unwrap_err();
    no_output(e, &dir.0, &["particles.spacing.x", "not a section"]);
}

#[test]
fn wrong_type_is_an_error_before_anything_runs() {
    let dir = scratch("type");
    let e = study(&args(&["time.cfl=0.1,fast"], &dir.0)).unwrap_err();
    no_output(e, &dir.0, &["time.cfl", "fast"]);
    let e = study(&args(&["particles.kernel=cubic_spline,gaussian"], &dir.0)).unwrap_err();
    no_output(e, &dir.0, &["particles.kernel", "gaussian"]);
    // Out of range is caught by the scene's own checks, naming the key.
    let e = study(&args(&["time.cfl=0.1,-1"], &dir.0)).unwrap_err();
    no_output(e, &dir.0, &["time.cfl", "-1"]);
    let e = study(&args(&["mesh.cell_size=0.5,0"], &dir.0)).unwrap_err();
    no_output(e, &dir.0, &["mesh.cell_size"]);
}

#[test]
fn too_many_combinations_need_force() {
    let dir = scratch("many");
    let e = study(&args(
        &[
            "particles.resolution=0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9",
            "time.cfl=0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8",
        ],
        &dir.0,
    ))
    .unwrap_err();
    no_output(
        e,
        &dir.0,
        &["72 combinations", &MAX_STUDY_RUNS.to_string(), "--force"],
    );
}

#[test]
fn overrides_set_scene_keys() {
    let set = |k: &str, v: &str| (k.to_string(), parse_value(v).unwrap());
    let base = Scene::load(Path::new(TINY), None).unwrap();
    let s = Scene::load_with_overrides(
        Path::new(TINY),
        None,
        &[
            set("material.mu", "100"), // an integer where the schema has a float
            set("time.cfl", "0.1"),
            set("body.0.radius", "0.25"),
            set("particles.kernel", "wendland_c2"),
            set("material.viscosity_form", "laplacian"),
            set("mesh.cell_size", "1"), // the file has no [mesh] section
        ],
    )
    .unwrap();
    assert_eq!(s.file.material.mu, 100.0);
    assert_eq!(s.file.time.cfl, 0.1);
    assert_eq!(s.file.mesh.cell_size, 1.0);
    assert_eq!(
        s.file.particles.kernel,
        ooze_sim::kernel::KernelKind::WendlandC2
    );
    assert_eq!(
        s.file.material.viscosity_form,
        ooze_sim::ViscosityForm::Laplacian
    );
    match &s.file.bodies[0] {
        ooze_sim::Body::Sphere { radius, .. } => assert_eq!(*radius, 0.25),
        other => panic!("{other:?}"),
    }
    // Everything else as loaded without overrides.
    assert_eq!(s.file.domain, base.file.domain);
    assert_eq!(s.file.material.rho0, base.file.material.rho0);
    let e = Scene::load_with_overrides(Path::new(TINY), None, &[set("body.3.radius", "1")])
        .unwrap_err();
    assert!(format!("{e:#}").contains("body.3.radius"), "{e:#}");
}

#[test]
fn quality_presets_set_their_knobs() {
    for q in [Quality::Draft, Quality::Default, Quality::High] {
        let s = Scene::load_with_overrides(Path::new(TINY), None, &q.overrides()).unwrap();
        let (res, cfl, _) = q.knobs();
        assert_eq!(s.file.particles.resolution, res);
        assert_eq!(s.file.time.cfl, cfl);
    }
    let (d, _, _) = Quality::Draft.knobs();
    let (h, _, _) = Quality::High.knobs();
    assert!(d < h);
}

#[test]
fn a_failing_run_is_recorded_not_fatal() {
    let dir = scratch("fails");
    // Thrown sideways at 100 m/s, the sphere leaves the 2 m domain: that run fails.
    let out = study(&args(
        &["body.0.velocity=[0.0, 0.0, 0.0],[100.0, 0.0, 0.0]"],
        &dir.0,
    ))
    .expect("the study goes on past a failed run");
    assert_eq!(out.rows.len(), 2);
    let failed = &out.rows[1];
    assert!(failed.failure.is_some(), "{:?}", failed.failure);
    assert!(failed.hausdorff.is_nan() && !failed.pareto);
    assert!(out.rows[0].is_reference && out.rows[0].failure.is_none());
    let csv = std::fs::read_to_string(dir.0.join("study.csv")).unwrap();
    assert!(csv.lines().nth(2).unwrap().contains(",true,"), "{csv}");
    let md = std::fs::read_to_string(dir.0.join("study.md")).unwrap();
    assert!(
        md.contains("run_01 (velocity=[100.0, 0.0, 0.0]) failed:"),
        "{md}"
    );
}

#[test]
fn a_mesh_only_knob_reuses_the_simulation() {
    let dir = scratch("meshknob");
    let out = study(&args(
        &["particles.resolution=0.5,1", "mesh.cell_size=0.5,1"],
        &dir.0,
    ))
    .expect("the study runs");
    assert_eq!(out.rows.len(), 4);
    // run_00 (0.5, 0.5) simulates; run_01 (0.5, 1) meshes its frame. The reference is
    // resolution 1, cell 0.5 (run_02); run_03 reuses it.
    assert_eq!(out.rows[0].sim_reused_from, None);
    assert_eq!(out.rows[1].sim_reused_from.as_deref(), Some("run_00"));
    assert_eq!(out.rows[2].sim_reused_from, None);
    assert!(out.rows[2].is_reference);
    assert_eq!(out.rows[3].sim_reused_from.as_deref(), Some("run_02"));
    assert_eq!(out.rows[1].steps, out.rows[0].steps);
    assert_eq!(out.rows[1].sim_wall_s, out.rows[0].sim_wall_s);
    // Same particles, other cells: the surface moves, the particles do not.
    let r3 = &out.rows[3];
    assert!(r3.hausdorff > 0.0 && r3.hausdorff < 0.1, "{}", r3.hausdorff);
    assert_eq!(r3.height_error, 0.0);
    assert_eq!(r3.energy_distance, 0.0);
    let report = RunDir::new(&r3.run_dir).read_report().unwrap();
    assert_eq!(report.scene.mesh.cell_size, 1.0);
    assert!(std::fs::read_to_string(dir.0.join("study.md"))
        .unwrap()
        .contains("run_03 (resolution=1 cell_size=1) differs from run_02 only in [mesh]/[render]"));
}
