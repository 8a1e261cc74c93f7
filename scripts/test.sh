#!/usr/bin/env bash
# The test command (README): installs what the tests need where it can, then runs every
# test of the workspace in release mode (the scenario tests simulate whole scenes).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo test --workspace --release "$@"
