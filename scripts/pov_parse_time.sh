#!/usr/bin/env bash
# Times POV-Ray's parse of one emitted frame with about 100k and 1M triangles, in ooze's
# compact format and, for comparison, a verbose one (full-precision floats with spaces).
# Usage: scripts/pov_parse_time.sh [N ...]   (default: 100000 1000000)
# Prints: triangles, style, .inc size, POV-Ray's own "Parse Time", and wall time of the
# whole povray run (16x12 pixels, no anti-aliasing, so parsing dominates).
set -euo pipefail
cd "$(dirname "$0")/.."
command -v povray >/dev/null || { echo "povray is not installed (apt-get install povray)" >&2; exit 1; }
cargo build --release -q -p ooze-pov --example parse_scene
bin=target/release/examples/parse_scene
work=$(mktemp -d "${TMPDIR:-/tmp}/ooze-parse.XXXXXX")
trap 'rm -rf "$work"' EXIT
sizes=("$@"); [ ${#sizes[@]} -gt 0 ] || sizes=(100000 1000000)
printf '%-10s %-8s %-10s %-12s %-10s\n' triangles style inc_MB parse_s wall_s
for n in "${sizes[@]}"; do
  for style in compact verbose; do
    dir="$work/$n-$style"
    "$bin" "$n" "$dir" "$style" >/dev/null
    tri=$(grep -m1 -A0 'face_indices' "$dir/pov/frame_0000.inc" | tr -dc '0-9')
    mb=$(awk -v b="$(stat -c %s "$dir/pov/frame_0000.inc")" 'BEGIN{printf "%.1f", b/1e6}')
    t0=$(date +%s.%N)
    log=$(cd "$dir/frames" && povray ../pov/scene.ini -D +SF0 +EF0 +O"$dir/frames/x.png" 2>&1) || { echo "$log" >&2; exit 1; }
    t1=$(date +%s.%N)
    parse=$(echo "$log" | sed -n 's/.*Parse Time:.*(\s*\([0-9.]*\) seconds).*/\1/p' | head -1)
    wall=$(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.2f", b-a}')
    printf '%-10s %-8s %-10s %-12s %-10s\n' "$tri" "$style" "$mb" "${parse:-?}" "$wall"
  done
done
