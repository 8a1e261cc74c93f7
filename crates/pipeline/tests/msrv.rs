//! The workspace's declared `rust-version` is true for the lock file: no locked dependency
//! (for the host platform) declares a newer minimum Rust. Reads `cargo metadata --locked
//! --offline`, so it checks exactly the versions `Cargo.lock` pins.

use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// `1.88`, `1.88.0` as (major, minor, patch); a missing part is 0.
fn version(s: &str) -> (u64, u64, u64) {
    let mut parts = s.trim().split('.').map(|p| {
        p.parse::<u64>()
            .unwrap_or_else(|_| panic!("`{s}` is not a Rust version"))
    });
    let mut next = || parts.next().unwrap_or(0);
    (next(), next(), next())
}

fn host_triple() -> String {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let out = Command::new(&rustc)
        .arg("-vV")
        .output()
        .unwrap_or_else(|e| panic!("cannot run `{rustc} -vV`: {e}"));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: "))
        .expect("`rustc -vV` prints `host: TRIPLE`")
        .trim()
        .to_string()
}

fn metadata() -> Value {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../Cargo.toml");
    // --filter-platform: dependencies of other platforms (Windows consoles, wasm) are not
    // downloaded here, and --offline cannot read their manifests.
    let out = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--locked", "--offline"])
        .args(["--filter-platform", &host_triple()])
        .arg("--manifest-path")
        .arg(&manifest)
        .output()
        .expect("cannot run cargo metadata");
    assert!(
        out.status.success(),
        "cargo metadata --locked --offline failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON")
}

/// The packages whose `rust_version` exceeds `declared`, as `name version (rust-version X)`.
fn newer_than(packages: &[Value], members: &[&str], declared: (u64, u64, u64)) -> Vec<String> {
    let mut found: Vec<String> = packages
        .iter()
        .filter(|p| !members.contains(&p["id"].as_str().unwrap_or_default()))
        .filter_map(|p| {
            let rv = p["rust_version"].as_str()?;
            let (name, ver) = (p["name"].as_str()?, p["version"].as_str()?);
            (version(rv) > declared).then(|| format!("{name} {ver} (rust-version {rv})"))
        })
        .collect();
    found.sort();
    found
}

#[test]
fn versions_compare_by_number_with_missing_parts_as_zero() {
    assert!(version("1.88.0") > version("1.87"));
    assert!(version("1.100") > version("1.99.9"));
    assert_eq!(version("1.88"), version("1.88.0"));
    assert!(version("1.88.1") > version("1.88"));
}

#[test]
fn a_dependency_needing_a_newer_rust_is_named() {
    let packages: Vec<Value> = serde_json::from_str(
        r#"[{"id": "a", "name": "old", "version": "1.0.0", "rust_version": "1.60"},
            {"id": "b", "name": "new", "version": "2.0.0", "rust_version": "1.88.0"},
            {"id": "c", "name": "none", "version": "3.0.0", "rust_version": null},
            {"id": "w", "name": "member", "version": "0.1.0", "rust_version": "1.99"}]"#,
    )
    .unwrap();
    assert_eq!(
        newer_than(&packages, &["w"], version("1.87")),
        vec!["new 2.0.0 (rust-version 1.88.0)".to_string()]
    );
    assert!(newer_than(&packages, &["w"], version("1.88")).is_empty());
}

#[test]
fn the_declared_rust_version_covers_every_locked_dependency() {
    let meta = metadata();
    let packages = meta["packages"].as_array().expect("packages");
    let members: Vec<&str> = meta["workspace_members"]
        .as_array()
        .expect("workspace_members")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    let declared: Vec<(&str, &str)> = packages
        .iter()
        .filter(|p| members.contains(&p["id"].as_str().unwrap_or_default()))
        .filter_map(|p| Some((p["name"].as_str()?, p["rust_version"].as_str()?)))
        .collect();
    let workspace = declared
        .iter()
        .find(|(name, _)| *name == "ooze-pipeline")
        .expect("ooze-pipeline is a member")
        .1;
    assert!(
        declared.iter().all(|(_, rv)| *rv == workspace),
        "every member that declares a rust-version declares the workspace's ({workspace}): {declared:?}"
    );
    let newer = newer_than(packages, &members, version(workspace));
    assert!(
        newer.is_empty(),
        "Cargo.toml declares rust-version = \"{workspace}\", but locked dependencies need a newer Rust: {}",
        newer.join(", ")
    );
}
