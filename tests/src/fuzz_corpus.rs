//! The fuzz targets' bodies (`fuzz/entry/src/lib.rs`, the same file the libFuzzer binaries
//! of `scripts/fuzz.sh` call) over the committed corpus `fuzz/corpus/<target>/`: every seed
//! and every input a fuzzing run kept or found crashing must return without a panic. This is
//! what CI runs of the fuzzing (seconds, stable toolchain); `scripts/fuzz.sh` fuzzes.

#[path = "../../fuzz/entry/src/lib.rs"]
mod entry;

use crate::util::root;

fn corpus(target: &str, run: fn(&[u8])) {
    let dir = root().join("fuzz/corpus").join(target);
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = e.unwrap().path();
        let data = std::fs::read(&path).unwrap();
        let ok = std::panic::catch_unwind(|| run(&data));
        assert!(
            ok.is_ok(),
            "fuzz target {target} panics on {}",
            path.display()
        );
        n += 1;
    }
    assert!(n >= 2, "{}: only {n} inputs", dir.display());
}

#[test]
fn the_fuzz_corpus_runs_without_a_panic() {
    corpus("scene", entry::scene);
    corpus("set", entry::set);
    corpus("ply", entry::ply);
    corpus("stl", entry::stl);
    corpus("frame", entry::frame);
    corpus("points", entry::points);
}
