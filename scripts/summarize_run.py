#!/usr/bin/env python3
"""Print a one-line physical summary of each run directory: height and spread history."""
import json, sys

for d in sys.argv[1:]:
    r = json.load(open(f"{d}/run.json"))
    fr = r["frames"]
    hts = [f["bbox_max"][1] for f in fr]
    spread = [max(f["bbox_max"][0] - f["bbox_min"][0], f["bbox_max"][2] - f["bbox_min"][2]) for f in fr]
    ke = [f["kinetic"] for f in fr]
    h0, hmin, hend = hts[0], min(hts), hts[-1]
    print(f"{d}: n={r['particles']} steps={r['steps']} wall={r['wall_time_s']:.1f}s "
          f"h0={h0:.3f} hmin={hmin:.3f} hend={hend:.3f} final/initial={hend/h0:.3f} "
          f"recovery={hend/hmin:.3f} spread_max={max(spread):.3f} KEend/peak={ke[-1]/max(ke):.4f} "
          f"derr_max={max(f['density_error_max'] for f in fr):.3f} err={r['error']}")
