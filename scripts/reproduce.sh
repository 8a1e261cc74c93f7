#!/usr/bin/env bash
# Reproduces the paper's two experiments end to end: simulates, meshes and renders the five
# paper scenes, builds Figure 1 (sphere a, b, c) and Figure 2 (bunny a, b) into docs/img/,
# and writes docs/reproduction.md with the measured table and the paper's claims checked.
#   scripts/reproduce.sh            # all five scenes (about 10-15 minutes on 2 cores)
#   OUT=out/reproduce scripts/reproduce.sh
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-out/reproduce}
cargo build --release --quiet
ooze=target/release/ooze
mkdir -p "$OUT" docs/img
for s in sphere_drop_a sphere_drop_b sphere_drop_c bunny_a bunny_b; do
  echo "reproduce: $s"
  "$ooze" run "scenes/$s.toml" --out "$OUT/$s" --force --no-render --quiet
  last=$(ls "$OUT/$s/meshes" | sed -n 's/^frame_\([0-9]*\)\.ply$/\1/p' | sort -n | tail -1)
  last=$((10#$last))
  camera=sphere_drop
  case $s in bunny_*) camera=bunny ;; esac
  # Only the three stages the figures show: initial, middle, final.
  for f in 0 $((last / 2)) "$last"; do
    "$ooze" render "$OUT/$s" --frames "$f" --width 320 --height 240 --camera "$camera" --quiet
  done
done
"$ooze" figure "$OUT/sphere_drop_a" "$OUT/sphere_drop_b" "$OUT/sphere_drop_c" --out docs/img/figure1.png --tile-width 240
"$ooze" figure "$OUT/bunny_a" "$OUT/bunny_b" --out docs/img/figure2.png --tile-width 240
python3 scripts/reproduction_report.py "$OUT" "$ooze" > docs/reproduction.md.tmp
mv docs/reproduction.md.tmp docs/reproduction.md
echo "reproduce: wrote docs/reproduction.md, docs/img/figure1.png, docs/img/figure2.png"
