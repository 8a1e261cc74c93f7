#!/usr/bin/env bash
# The test command (README): installs what the tests need where it can, then runs every
# test of the workspace in release mode (the scenario tests simulate whole scenes).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo test --workspace --release "$@"
# Smoke of the whole-run benchmark (scripts/bench_paper.sh, ooze and the naive baseline): one frame.
bash scripts/bench_paper.sh --until 0.04 --out out/bench_paper_smoke sphere_drop_b
