//! `particles.sampling`: the default (conforming, and run.json's scene without the key)
//! gives the sphere drop's ball its volume in particles, round(4/3 pi R^3 / dx^3) = 2636;
//! `--set particles.sampling=lattice` keeps the paper's lattice (2601).

use ooze_pipeline::Scene;
use std::path::Path;

fn scene(overrides: &[(String, toml::Value)]) -> Scene {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenes/sphere_drop_b.toml"
    ));
    Scene::load_with_overrides(path, None, overrides).unwrap()
}

#[test]
fn sampling_key_selects_the_sampler() {
    let conforming = scene(&[]);
    let dx: f64 = 0.1167;
    let expected = (4.0 / 3.0 * std::f64::consts::PI / dx.powi(3)).round() as usize;
    assert_eq!(expected, 2636);
    assert_eq!(conforming.initial_state().positions.len(), expected);
    let json = serde_json::to_string(&conforming.file).unwrap();
    assert!(!json.contains("sampling"), "{json}");

    let set = [(
        "particles.sampling".to_string(),
        toml::Value::String("lattice".into()),
    )];
    let lattice = scene(&set);
    assert_eq!(lattice.initial_state().positions.len(), 2601);
    assert!(serde_json::to_string(&lattice.file)
        .unwrap()
        .contains(r#""sampling":"lattice""#));
}
