//! Every bad-input fixture under `tests/fixtures/bad/` gives the message on its first line
//! (`# expect: ...`), naming the file, and `ooze run` leaves no output behind.

use crate::util::{root, temp_dir};
use ooze_pipeline::NoProgress;
use ooze_pipeline::{run, RunSettings};

#[test]
fn every_bad_input_fixture_gives_its_expected_message_and_writes_nothing() {
    let dir = root().join("tests/fixtures/bad");
    let mut fixtures: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    fixtures.sort();
    assert!(fixtures.len() >= 15, "only {} fixtures", fixtures.len());
    let tmp = temp_dir("bad-input");
    for path in fixtures {
        let text = std::fs::read_to_string(&path).unwrap();
        let expect = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .expect("first line: # expect: ...");
        let out = tmp.join(path.file_stem().unwrap());
        let settings = RunSettings::new(&path, &out);
        let err = match run(&settings, &NoProgress) {
            Ok(_) => panic!("{}: expected an error", path.display()),
            Err(e) => format!("{e:#}"),
        };
        assert!(
            err.contains(expect),
            "{}:\n  expected: {expect}\n  got: {err}",
            path.display()
        );
        let name = path.file_name().unwrap().to_string_lossy();
        assert!(
            err.contains(&*name),
            "{}: the message does not name the file: {err}",
            path.display()
        );
        assert!(
            !out.exists(),
            "{}: output folder written despite the error",
            path.display()
        );
    }
}

#[test]
fn a_missing_scene_file_is_named() {
    let settings = RunSettings {
        scene: Some("no/such/scene.toml".into()),
        ..Default::default()
    };
    let err = format!("{:#}", run(&settings, &NoProgress).unwrap_err());
    assert!(
        err.contains("cannot read scene file no/such/scene.toml"),
        "{err}"
    );
}

#[test]
fn the_binary_exits_non_zero_on_bad_input() {
    let fixture = root().join("tests/fixtures/bad/negative_parameter.toml");
    let code = ooze_cli::main_with_args([
        "ooze".into(),
        "run".into(),
        fixture.into_os_string(),
        "--quiet".into(),
    ]);
    assert_eq!(code, std::process::ExitCode::FAILURE);
}
