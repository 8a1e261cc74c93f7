#!/usr/bin/env bash
# Reproduces docs/tradeoff.md: the sphere-drop and bunny studies (`ooze study`, every run to
# t = 0.6 s) and the cost-against-particle-count measurement (10k to 1M particles).
# About 13 minutes on 2 cores. usage: scripts/bench_tradeoff.sh [OUT_DIR] [THREADS]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/tradeoff}
threads=${2:-2}
cargo build --release -p ooze-cli
cargo build --release -p ooze-sim --example scaling
ooze=target/release/ooze
"$ooze" study scenes/sphere_drop_b.toml \
  --vary particles.resolution=0.25,0.5,1,2 --vary time.cfl=0.1,0.25 \
  --vary particles.kernel=cubic_spline,wendland_c2 \
  --reference particles.resolution=4,time.cfl=0.1,particles.kernel=cubic_spline \
  --until 0.6 --threads "$threads" --out "$out/study_sphere_drop_b"
# At cfl 0.25, the scene's value when docs/tradeoff.md's table was measured (now 1.0).
"$ooze" study scenes/bunny_a.toml \
  --vary particles.resolution=0.25,0.5,1 --vary material.viscosity_form=morris,laplacian \
  --vary mesh.cell_size=0.5,1 \
  --reference particles.resolution=2,material.viscosity_form=morris,mesh.cell_size=0.5 \
  --set time.cfl=0.25 --until 0.6 --threads "$threads" --out "$out/study_bunny_a"
RAYON_NUM_THREADS=$threads target/release/examples/scaling 3 4 16 64 128 385 | tee "$out/scaling.txt"
echo "tables: $out/study_sphere_drop_b/study.md $out/study_bunny_a/study.md $out/scaling.txt"
