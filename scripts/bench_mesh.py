#!/usr/bin/env python3
"""Meshes the same particle frames with ooze and with splashsurf 0.14.1, side by side.

usage: scripts/bench_mesh.py [--out DIR] [--repeat N] [--cases a,b,...] [--threads 2]
                            [--pairing iso,defaults]

Both tools get the same particle file, particle radius r = spacing / 2, smoothing length
(splashsurf's `-l` = h / r), cube size (splashsurf's `-c` in r, ooze's `--cell-size` in
spacings = c / 2), iso threshold and rest density, and the same number of threads. Each
run reads the frame and writes a PLY. Reported per tool: wall time (median of --repeat runs),
CPU time, peak resident memory, triangles and enclosed volume (from `ooze compare`, which
also checks that both meshes are closed and gives the Hausdorff distance between them).

Cases (frames are generated under --out once and reused):
  ball50k      50k-particle lattice ball, summation densities, h = 1.2 dx, cube 0.5 r
  ball1m       1M-particle lattice ball, same, cube 0.5 r
  ball1m_c1    the same frame, cube 1.0 r
  drop400      frame 0 of `ooze run scenes/sphere_drop_b.toml --resolution 400` (1.05M
               particles, the simulator's rest densities, h = 1.3 dx), cube 0.5 r
  drop400_sum  the same positions with summation densities (what splashsurf computes)

Foreign files (issue 13: `ooze mesh FILE` with splashsurf's flags, both tools computing
summation densities from bare positions, r = 0.005 m, -l 2.4, -c 1.0, -t 0.6):
  xyz_ball50k  the ball50k positions as splashsurf's binary XYZ
  xyz_ball1m   the ball1m positions as XYZ
  xyz_dam176k  a jittered dam-break block, 176,000 particles (80 x 55 x 40), as XYZ
  ply_ball50k  the ball50k positions as a numpy-written PLY (double x y z, an int property,
               an element before `vertex`); splashsurf, which reads only float
               coordinates, meshes the XYZ of the same positions

Sequence (issue 14): seq_drop, the 121 frames of `ooze run scenes/sphere_drop_b.toml` (2636
particles, the default conforming sample), `ooze mesh RUN --format ply` against `splashsurf reconstruct RUN/particles/frame_{}.ply`
(-c 1 r, -t 0.5, the frame's h and rest density).

--pairing (foreign files and seq_drop): iso = ooze `--kernel isotropic --smoothing-iterations 0`
against splashsurf's default (both isotropic, unsmoothed); defaults = ooze's defaults
(anisotropic, 10 smoothing iterations, normals) against splashsurf with
`--mesh-smoothing-iters 10 --mesh-smoothing-weights=on --normals=on`. Each tool runs
--repeat times, alternating with the other; the table gives the median wall and CPU time of
each and the median of the pairs' ratios (ooze / splashsurf, each ooze run against the
splashsurf run right after it: the issue's target is <= 0.5).

splashsurf recomputes densities from the positions (SPH sum); ooze uses the frame's. For
the balls and drop400_sum the frame carries the SPH sum, so both see the same colour field;
for drop400 it carries rho0, so the surfaces differ by design (see docs/mesh.md).
"""
import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
OOZE = TARGET / "release/ooze"
BALL = TARGET / "release/examples/ball_frame"


def sh(cmd, **kw):
    print("+", " ".join(str(c) for c in cmd), file=sys.stderr)
    subprocess.run([str(c) for c in cmd], check=True, **kw)


def timed(cmd, env=None):
    """Runs cmd; returns (wall s, cpu s, peak RSS MiB). The peak comes from /usr/bin/time
    where it exists: a child forked from this script reports at least the script's own
    resident size (numpy and the frames, 136 MiB here) as its ru_maxrss."""
    print("+", " ".join(str(c) for c in cmd), file=sys.stderr)
    gnu_time = Path("/usr/bin/time")
    rss_file = Path(os.environ.get("TMPDIR", "/tmp")) / f"bench_mesh_rss_{os.getpid()}"
    wrap = [str(gnu_time), "-f", "%M", "-o", str(rss_file)] if gnu_time.exists() else []
    t0 = time.perf_counter()
    p = subprocess.Popen(wrap + [str(c) for c in cmd], env=env, stdout=subprocess.DEVNULL)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"failed: {' '.join(str(c) for c in cmd)}")
    peak = ru.ru_maxrss / 1024.0
    if wrap:
        peak = int(rss_file.read_text().split()[-1]) / 1024.0
        rss_file.unlink()
    return wall, ru.ru_utime + ru.ru_stime, peak


# Like with like (`--pairing`): `iso` is ooze's isotropic, unsmoothed field against
# splashsurf's default (isotropic, no smoothing); `defaults` is ooze's defaults (anisotropic
# kernels, 10 volume-kept smoothing iterations, vertex normals) against splashsurf's nearest
# options (10 weighted smoothing iterations, vertex normals; splashsurf 0.14.1 has no
# anisotropic kernels).
OOZE_FIELD = {"iso": ["--kernel", "isotropic", "--smoothing-iterations", 0], "defaults": []}
SPLASHSURF_FIELD = {"iso": [], "defaults": ["--mesh-smoothing-iters", 10,
                                            "--mesh-smoothing-weights=on", "--normals=on"]}


def alternate(ooze_cmd, ss_cmd, repeat, env):
    """Runs the two commands alternately `repeat` times, back to back; the median wall and
    CPU time of each (separately), the median of the per-pair wall ratios (ooze's run
    against the splashsurf run right after it, so that both saw the same machine load), and
    the largest peak RSS."""
    runs = {"ooze": [], "splashsurf": []}
    for _ in range(repeat):
        for tool, cmd in (("ooze", ooze_cmd), ("splashsurf", ss_cmd)):
            runs[tool].append(timed(cmd, env))
    out = {tool: {"wall_s": statistics.median(m[0] for m in ms),
                  "cpu_s": statistics.median(m[1] for m in ms),
                  "wall_runs": [m[0] for m in ms], "cpu_runs": [m[1] for m in ms],
                  "peak_mib": max(m[2] for m in ms), "runs": len(ms)}
           for tool, ms in runs.items()}
    pairs = list(zip(runs["ooze"], runs["splashsurf"]))
    out["pair_wall_ratio"] = statistics.median(o[0] / s[0] for o, s in pairs)
    out["pair_cpu_ratio"] = statistics.median(o[1] / s[1] for o, s in pairs)
    return out


def frame_meta(path):
    meta = {}
    with open(path, "rb") as f:
        for line in f:
            line = line.decode("ascii", "replace").strip()
            if line.startswith("comment ooze_"):
                k, v = line[len("comment ooze_"):].split(" ", 1)
                meta[k] = v
            if line.startswith("element vertex"):
                meta["particles"] = int(line.split()[2])
            if line == "end_header":
                break
    return meta


def ply_positions(path):
    """x y z of an ooze frame (binary little-endian float properties)."""
    import numpy as np
    raw = Path(path).read_bytes()
    end = raw.index(b"end_header\n") + len(b"end_header\n")
    props = [l.split()[2] for l in raw[:end].decode().splitlines() if l.startswith("property float")]
    n = int(frame_meta(path)["particles"])
    a = np.frombuffer(raw[end:end + 4 * len(props) * n], dtype="<f4").reshape(n, len(props))
    return a[:, [props.index("x"), props.index("y"), props.index("z")]].copy()


def write_foreign(out, name, ball50k, ball1m):
    """The foreign-file case `name`: (file for ooze, file for splashsurf, particles)."""
    import numpy as np
    d = out / "foreign"
    d.mkdir(parents=True, exist_ok=True)
    xyz = d / f"{name}.xyz"
    if name == "xyz_dam176k":
        if not xyz.exists():
            g = np.stack(np.meshgrid(np.arange(80), np.arange(55), np.arange(40), indexing="ij"), -1)
            p = g.reshape(-1, 3).astype(np.float32) * 0.01
            p += np.random.default_rng(1).uniform(-0.001, 0.001, p.shape).astype(np.float32)
            p.astype("<f4").tofile(xyz)
        return xyz, xyz, 80 * 55 * 40
    src = ball50k if name.endswith("ball50k") else ball1m
    p = ply_positions(src)
    base = d / ("xyz_ball50k.xyz" if name.endswith("ball50k") else "xyz_ball1m.xyz")
    if not base.exists():
        p.astype("<f4").tofile(base)
    if name.startswith("ply_"):
        ply = d / f"{name}.ply"
        if not ply.exists():
            v = np.zeros(len(p), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("id", "<i4")])
            v["x"], v["y"], v["z"], v["id"] = p[:, 0], p[:, 1], p[:, 2], np.arange(len(p))
            h = ("ply\nformat binary_little_endian 1.0\ncomment numpy\nelement camera 1\nproperty float fov\n"
                 f"element vertex {len(p)}\nproperty double x\nproperty double y\nproperty double z\n"
                 "property int id\nend_header\n")
            ply.write_bytes(h.encode() + np.float32(1.0).tobytes() + v.tobytes())
        return ply, base, len(p)
    return base, base, len(p)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "out/bench_mesh"))
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cases", default="ball50k,ball1m,ball1m_c1,drop400,drop400_sum")
    ap.add_argument("--iso", type=float, default=0.5)
    ap.add_argument("--pairing", default="iso,defaults",
                    help="foreign files: iso (ooze isotropic unsmoothed vs splashsurf's default), "
                         "defaults (ooze's defaults vs splashsurf smoothing + normals), or both")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    splashsurf = shutil.which("splashsurf")
    if not splashsurf:
        sh(["cargo", "install", "splashsurf", "--version", "0.14.1", "--locked"])
        splashsurf = shutil.which("splashsurf") or str(Path.home() / ".cargo/bin/splashsurf")
    sh(["cargo", "build", "--release", "-p", "ooze-cli"], cwd=ROOT)
    sh(["cargo", "build", "--release", "-p", "ooze-mesh", "--example", "ball_frame"], cwd=ROOT)

    frames = {
        "ball50k": lambda d: sh([BALL, d, 50000, "--spacing", 0.01, "--smoothing-ratio", 1.2]),
        "ball1m": lambda d: sh([BALL, d, 1000000, "--spacing", 0.01, "--smoothing-ratio", 1.2]),
        "drop400": lambda d: sh([OOZE, "run", ROOT / "scenes/sphere_drop_b.toml", "--resolution", 400,
                                 "--until", 0, "--no-mesh", "--no-render", "--quiet", "--out", d]),
        "drop400_sum": lambda d: (frames["drop400"](out / "drop400")
                                  if not (out / "drop400/particles/frame_0000.ply").exists() else None,
                                  sh([BALL, d, "--resum", out / "drop400/particles/frame_0000.ply"])),
    }
    cases = {"ball50k": ("ball50k", 0.5), "ball1m": ("ball1m", 0.5), "ball1m_c1": ("ball1m", 1.0),
             "drop400": ("drop400", 0.5), "drop400_sum": ("drop400_sum", 0.5)}
    env = dict(os.environ, RAYON_NUM_THREADS=str(a.threads))
    rows = []
    for name in a.cases.split(","):
        if name in ("xyz_ball50k", "xyz_ball1m", "xyz_dam176k", "ply_ball50k"):
            for src in ("ball50k", "ball1m"):
                if name.endswith(src) and not (out / src / "particles/frame_0000.ply").exists():
                    frames[src](out / src)
            ours, theirs, count = write_foreign(out, name, out / "ball50k/particles/frame_0000.ply",
                                                out / "ball1m/particles/frame_0000.ply")
            r, l, c, t = 0.005, 2.4, 1.0, 0.6
            base = [OOZE, "mesh", ours, "-r", r, "-l", l, "-c", c, "-t", t, "--quiet"]
            ss_base = [splashsurf, "reconstruct", theirs, "-r", r, "-l", l, "-c", c, "-t", t,
                       "-n", a.threads, "-q"]
            for pairing in a.pairing.split(","):
                tag = f"{name}_{pairing}"
                o_out, s_out = out / f"{tag}_ooze.ply", out / f"{tag}_splashsurf.ply"
                ooze_cmd = base + OOZE_FIELD[pairing] + ["-o", o_out]
                ss_cmd = ss_base + SPLASHSURF_FIELD[pairing] + ["-o", s_out]
                best = alternate(ooze_cmd, ss_cmd, a.repeat, env)
                cmp = subprocess.run([str(OOZE), "compare", str(o_out), str(s_out), "--json"],
                                     check=True, capture_output=True, text=True)
                cj = json.loads(cmp.stdout)["comparison"]
                rows.append({
                    "case": name, "pairing": pairing, "particles": count, "h_over_r": l,
                    "cube_over_r": c,
                    "ooze": {**best["ooze"], "triangles": cj["a"]["triangles"], "volume": cj["a"]["volume"]},
                    "splashsurf": {**best["splashsurf"], "triangles": cj["b"]["triangles"],
                                   "volume": cj["b"]["volume"]},
                    "volume_rel_diff": cj["volume_relative_difference"],
                    "pair_wall_ratio": best["pair_wall_ratio"], "pair_cpu_ratio": best["pair_cpu_ratio"],
                    "hausdorff_over_dx": cj["hausdorff"] / (2 * r),
                    "commands": {"ooze": " ".join(map(str, ooze_cmd)),
                                 "splashsurf": " ".join(map(str, ss_cmd))},
                })
            continue
        if name == "seq_drop":
            # Issue 14: every frame of the sphere drop (121), ooze's run directory against
            # splashsurf's `{}` sequence of the same particle files (processed one after the
            # other, each with all threads: splashsurf's default).
            d = out / "seq_drop"
            if not (d / "particles/frame_0120.ply").exists():
                sh([OOZE, "run", ROOT / "scenes/sphere_drop_b.toml", "--no-mesh", "--no-render",
                    "--quiet", "--force", "--out", d])
            meta = frame_meta(d / "particles/frame_0000.ply")
            dx, h, rho0 = float(meta["spacing"]), float(meta["h"]), float(meta["rho0"])
            r = dx / 2
            nframes = len(list((d / "particles").glob("frame_*.ply")))
            for pairing in a.pairing.split(","):
                ss_dir = out / f"seq_drop_{pairing}_splashsurf"
                ss_dir.mkdir(exist_ok=True)
                ooze_cmd = [OOZE, "mesh", d, "--format", "ply", "--quiet"] + OOZE_FIELD[pairing]
                if pairing == "iso":
                    # Like with like: splashsurf's threshold below (ooze's default is 0.44).
                    ooze_cmd += ["--iso", 0.5]
                ss_cmd = [splashsurf, "reconstruct", d / "particles/frame_{}.ply", "-r", r, "-l", h / r,
                          "-c", 1.0, "-t", 0.5, "--rest-density", rho0, "-n", a.threads, "-q",
                          "-o", ss_dir / "frame_{}.ply"] + SPLASHSURF_FIELD[pairing]
                best = alternate(ooze_cmd, ss_cmd, a.repeat, env)
                o_mesh = out / f"seq_drop_{pairing}_ooze_0060.ply"
                shutil.copyfile(d / "meshes/frame_0060.ply", o_mesh)
                ss_mesh = next(ss_dir.glob("frame_*60.ply"))
                cmp = subprocess.run([str(OOZE), "compare", str(o_mesh), str(ss_mesh), "--json"],
                                     check=True, capture_output=True, text=True)
                c = json.loads(cmp.stdout)["comparison"]
                rows.append({
                    "case": f"seq_drop ({nframes} frames; mesh of frame 60)", "pairing": pairing,
                    "particles": meta["particles"], "h_over_r": h / r, "cube_over_r": 1.0,
                    "ooze": {**best["ooze"], "triangles": c["a"]["triangles"], "volume": c["a"]["volume"]},
                    "splashsurf": {**best["splashsurf"], "triangles": c["b"]["triangles"],
                                   "volume": c["b"]["volume"]},
                    "volume_rel_diff": c["volume_relative_difference"],
                    "pair_wall_ratio": best["pair_wall_ratio"], "pair_cpu_ratio": best["pair_cpu_ratio"],
                    "hausdorff_over_dx": c["hausdorff"] / dx,
                    "commands": {"ooze": " ".join(map(str, ooze_cmd)),
                                 "splashsurf": " ".join(map(str, ss_cmd))},
                })
            continue
        src, cube = cases[name]
        d = out / src
        frame = d / "particles/frame_0000.ply"
        if not frame.exists():
            frames[src](d)
        meta = frame_meta(frame)
        dx, h, rho0 = float(meta["spacing"]), float(meta["h"]), float(meta["rho0"])
        r = dx / 2
        ss_out = out / f"{name}_splashsurf.ply"
        # The isotropic, unsmoothed field: the one splashsurf computes (ooze's default adds
        # anisotropic kernels and smoothing; docs/mesh.md, "Anisotropic kernels and smoothing").
        ooze_cmd = [OOZE, "mesh", d, "--cell-size", cube / 2, "--iso", a.iso, "--kernel", "isotropic",
                    "--smoothing-iterations", 0, "--format", "ply", "--quiet"]
        ss_cmd = [splashsurf, "reconstruct", frame, "-r", r, "-l", h / r, "-c", cube, "-t", a.iso,
                  "--rest-density", rho0, "-n", a.threads, "-q", "-o", ss_out]
        best = alternate(ooze_cmd, ss_cmd, a.repeat, env)
        ooze_mesh = d / "meshes/frame_0000.ply"
        ooze_named = out / f"{name}_ooze.ply"
        shutil.copyfile(ooze_mesh, ooze_named)
        cmp = subprocess.run([str(OOZE), "compare", str(ooze_named), str(ss_out), "--json"],
                             check=True, capture_output=True, text=True)
        c = json.loads(cmp.stdout)["comparison"]
        rows.append({
            "case": name, "pairing": "iso", "particles": meta["particles"], "h_over_r": h / r,
            "cube_over_r": cube,
            "ooze": {**best["ooze"], "triangles": c["a"]["triangles"], "volume": c["a"]["volume"]},
            "splashsurf": {**best["splashsurf"], "triangles": c["b"]["triangles"], "volume": c["b"]["volume"]},
            "volume_rel_diff": c["volume_relative_difference"], "hausdorff_over_dx": c["hausdorff"] / dx,
            "pair_wall_ratio": best["pair_wall_ratio"], "pair_cpu_ratio": best["pair_cpu_ratio"],
            "commands": {"ooze": " ".join(map(str, ooze_cmd)), "splashsurf": " ".join(map(str, ss_cmd))},
        })
    (out / "bench_mesh.json").write_text(json.dumps(rows, indent=2))
    load = os.getloadavg()
    print(f"\n{a.threads} threads, {a.repeat} alternate runs each, median times; load average "
          f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} on {os.cpu_count()} cores. Times include "
          "reading the frames and writing the PLY. Ratios: the median over the alternated pairs "
          "of ooze's run / the splashsurf run right after it.\n")
    print("| case | pairing | particles | cube | tool | wall (s) | CPU (s) | peak RSS (MiB) | triangles | "
          "volume | ooze/splashsurf wall | CPU | vol. diff | Hausdorff |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        o, s = r["ooze"], r["splashsurf"]
        for tool, m in (("ooze", o), ("splashsurf", s)):
            extra = (f"{r['pair_wall_ratio']:.2f}x | {r['pair_cpu_ratio']:.2f}x | "
                     f"{100 * r['volume_rel_diff']:+.3f}% | {r['hausdorff_over_dx']:.3f} dx"
                     if tool == "ooze" else " | | | ")
            print(f"| {r['case']} | {r['pairing']} | {r['particles']} | {r['cube_over_r']} r | {tool} | "
                  f"{m['wall_s']:.2f} | {m['cpu_s']:.2f} | {m['peak_mib']:.0f} | {m['triangles']} | "
                  f"{m['volume']:.6g} | {extra} |")
    print(f"\nraw numbers and commands: {out / 'bench_mesh.json'}")


if __name__ == "__main__":
    main()
