//! The binary on bad input: a non-zero exit and each cause of the error printed once.

use std::process::Command;

fn ooze(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_ooze"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_missing_file_names_the_file_and_its_cause_once() {
    let missing = "/nonexistent/ooze/a.ply";
    for args in [
        vec!["compare", missing, missing],
        vec!["mesh", "/nonexistent/ooze", "--quiet"],
        vec!["run", "/nonexistent/ooze/scene.toml", "--quiet"],
    ] {
        let (ok, err) = ooze(&args);
        assert!(!ok, "{args:?} succeeded");
        assert!(err.contains("/nonexistent/ooze"), "{args:?}: {err}");
        // The OS's reason (errno 2) at most once, not once per layer of the error (`ooze
        // mesh` on a path that is neither a run directory nor a particle file says so in
        // its own words, with no OS error to quote).
        assert!(err.matches("(os error 2)").count() <= 1, "{args:?}: {err}");
        assert!(
            err.contains("(os error 2)") || err.contains("no such particle file or run directory"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn a_missing_mesh_names_the_scene_the_key_the_value_and_its_cause_once() {
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/fixtures/bad/missing_mesh.toml"
    );
    let (ok, err) = ooze(&["run", scene, "--out", "/nonexistent/ooze/out", "--quiet"]);
    assert!(!ok, "{err}");
    assert!(
        err.contains("missing_mesh.toml: body[0].path = \"no_such_mesh.ply\": "),
        "{err}"
    );
    assert_eq!(err.matches("no_such_mesh.ply").count(), 2, "{err}");
    assert_eq!(err.matches("(os error 2)").count(), 1, "{err}");
}
