#!/usr/bin/env python3
"""Reads mesh files written by ooze with an independent reader (trimesh) and checks them.

usage: check_mesh.py FILE [--vertices N] [--faces N] [--volume V] [--closed]

Prints one JSON line per file: counts, watertightness, winding consistency, volume, area.
Exits 1 when an expectation fails, 2 when the file cannot be read or trimesh is missing.
STL has no shared vertices; trimesh merges equal positions, so its vertex count is the
welded one, which for ooze's meshes equals the PLY's.
"""
import argparse
import json
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--vertices", type=int)
    ap.add_argument("--faces", type=int)
    ap.add_argument("--volume", type=float, help="expected enclosed volume (relative tolerance 1e-5)")
    ap.add_argument("--closed", action="store_true", help="require a watertight, consistently wound mesh")
    a = ap.parse_args()
    try:
        import trimesh
    except ImportError:
        print("check_mesh.py: python module trimesh is missing (scripts/setup.sh installs it)", file=sys.stderr)
        return 2
    try:
        # process=True merges duplicate vertices (needed for STL); it does not drop faces.
        m = trimesh.load(a.file, force="mesh", process=True)
    except Exception as e:  # trimesh raises many kinds
        print(f"{a.file}: trimesh cannot read it: {e}", file=sys.stderr)
        return 2
    out = {
        "file": a.file,
        "vertices": int(len(m.vertices)),
        "faces": int(len(m.faces)),
        "watertight": bool(m.is_watertight),
        "winding_consistent": bool(m.is_winding_consistent),
        "volume": float(m.volume),
        "area": float(m.area),
    }
    print(json.dumps(out))
    bad = []
    if a.vertices is not None and out["vertices"] != a.vertices:
        bad.append(f"vertices {out['vertices']} != {a.vertices}")
    if a.faces is not None and out["faces"] != a.faces:
        bad.append(f"faces {out['faces']} != {a.faces}")
    if a.volume is not None and abs(out["volume"] - a.volume) > 1e-5 * abs(a.volume):
        bad.append(f"volume {out['volume']} != {a.volume}")
    if a.closed and not (out["watertight"] and out["winding_consistent"] and out["volume"] > 0):
        bad.append("not closed, consistently wound and outward")
    for b in bad:
        print(f"{a.file}: {b}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
