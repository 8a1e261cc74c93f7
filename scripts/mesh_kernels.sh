#!/usr/bin/env bash
# docs/img/mesh_kernels.png: frame 0 of the sphere drop (top row) and the bunny (bottom row)
# with the default sample, meshed three ways (isotropic kernels unsmoothed, anisotropic
# kernels unsmoothed, the defaults: anisotropic with the default smoothing), each rendered by
# POV-Ray and put side by side (Python PIL, installed here where missing).
#   scripts/mesh_kernels.sh            # about a minute on 2 cores
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-out/mesh_kernels}
cargo build --release --quiet
ooze=target/release/ooze
python3 -c "import PIL" 2>/dev/null || python3 -m pip install -q pillow
rm -rf "$OUT"
mkdir -p "$OUT" docs/img
for s in sphere_drop_b bunny_b; do
  "$ooze" run "scenes/$s.toml" --until 0 --no-mesh --no-render --out "$OUT/$s" --force --quiet
  for way in isotropic anisotropic defaults; do
    d="$OUT/${s}_$way"
    mkdir -p "$d"
    cp -r "$OUT/$s/." "$d/"
    case $way in
      isotropic) "$ooze" mesh "$d" --kernel isotropic --smoothing-iterations 0 --quiet ;;
      anisotropic) "$ooze" mesh "$d" --kernel anisotropic --smoothing-iterations 0 --quiet ;;
      defaults) "$ooze" mesh "$d" --quiet ;;
    esac
    "$ooze" render "$d" --frames 0 --width 400 --height 300 --quiet
  done
done
python3 - "$OUT" <<'EOF'
import glob, sys
from PIL import Image
out = sys.argv[1]
rows = []
for s in ["sphere_drop_b", "bunny_b"]:
    tiles = []
    for way in ["isotropic", "anisotropic", "defaults"]:
        pngs = sorted(glob.glob(f"{out}/{s}_{way}/frames/*.png"))
        if not pngs:
            sys.exit(f"mesh_kernels: no render in {out}/{s}_{way}/frames")
        tiles.append(Image.open(pngs[0]).convert("RGB"))
    rows.append(tiles)
w, h = rows[0][0].size
sheet = Image.new("RGB", (3 * w, len(rows) * h), "white")
for r, tiles in enumerate(rows):
    for c, t in enumerate(tiles):
        sheet.paste(t.resize((w, h)), (c * w, r * h))
sheet.save("docs/img/mesh_kernels.png.tmp.png")
EOF
mv docs/img/mesh_kernels.png.tmp.png docs/img/mesh_kernels.png
echo "mesh_kernels: wrote docs/img/mesh_kernels.png"
