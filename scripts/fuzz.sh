#!/usr/bin/env bash
# Fuzzes ooze's input readers with cargo-fuzz (libFuzzer; needs a nightly toolchain and
# cargo-fuzz: scripts/setup.sh --fuzz installs cargo-fuzz). Targets (fuzz/fuzz_targets/):
# scene (scene files), set (--set KEY=VALUE lines), ply (mesh bodies), stl, frame (particle
# frames), points (foreign particle files for `ooze mesh FILE`: PLY, VTK, VTU, XYZ). Usage:
#   scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]    (default 600 s, every target)
#   scripts/fuzz.sh --smoke                             (each target 5 s: a check that it builds and runs)
# Each run is bounded: -rss_limit_mb=2048 (a larger resident set, or one allocation
# above it, is a failure; FUZZ_RSS_MB overrides), and -max_len=65536. New inputs it keeps
# go into fuzz/corpus/TARGET, or into FUZZ_WORK/TARGET when FUZZ_WORK is set (the repo's
# corpus is then only read). `scripts/fuzz.sh --merge [TARGET...]` then adds to
# fuzz/corpus/TARGET only the inputs of FUZZ_WORK/TARGET that add coverage edges
# (libFuzzer -set_cover_merge=1 -use_counters=0), so the repo's corpus stays small.
# libFuzzer's final stats (stat::number_of_executed_units, stat::peak_rss_mb) end each run;
# a crash is written to fuzz/artifacts/TARGET/ and fails the script: copy it into
# fuzz/corpus/TARGET/ so tests/src/fuzz_corpus.rs (the normal suite) keeps it as a
# regression test once fixed.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=600
merge=0
if [ "${1:-}" = "--merge" ]; then merge=1; shift; fi
if [ "${1:-}" = "--smoke" ]; then secs=5; shift; elif [[ "${1:-}" =~ ^[0-9]+$ ]]; then secs=$1; shift; fi
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(scene set ply stl frame points)
if ! cargo +nightly --version >/dev/null 2>&1; then
  echo "fuzz.sh: no nightly toolchain (rustup toolchain install nightly)" >&2; exit 1
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "fuzz.sh: cargo-fuzz is missing (scripts/setup.sh --fuzz)" >&2; exit 1
fi
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/fuzz/target}"
if [ $merge = 1 ]; then
  [ -n "${FUZZ_WORK:-}" ] || { echo "fuzz.sh: --merge needs FUZZ_WORK (the runs' corpus)" >&2; exit 1; }
  for t in "${targets[@]}"; do
    cargo +nightly fuzz run --fuzz-dir fuzz "$t" "fuzz/corpus/$t" "$FUZZ_WORK/$t" -- \
      -set_cover_merge=1 -use_counters=0 -rss_limit_mb="${FUZZ_RSS_MB:-2048}" -max_len=65536 -timeout=20
  done
  exit 0
fi
for t in "${targets[@]}"; do
  echo "fuzz.sh: $t for $secs s"
  # The seed corpus is read, and new finds added, in fuzz/corpus/$t.
  corpora=("fuzz/corpus/$t")
  if [ -n "${FUZZ_WORK:-}" ]; then mkdir -p "$FUZZ_WORK/$t"; corpora=("$FUZZ_WORK/$t" "fuzz/corpus/$t"); fi
  cargo +nightly fuzz run --fuzz-dir fuzz "$t" "${corpora[@]}" -- \
    -max_total_time="$secs" -rss_limit_mb="${FUZZ_RSS_MB:-2048}" -max_len=65536 -timeout=20 -print_final_stats=1
done
echo "fuzz.sh: no crash in ${targets[*]} (${secs} s each)"
