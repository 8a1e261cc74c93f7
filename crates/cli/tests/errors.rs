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
        // The OS's reason (errno 2) once, not once per layer of the error.
        assert_eq!(err.matches("(os error 2)").count(), 1, "{args:?}: {err}");
    }
}
