#!/usr/bin/env bash
# The paper's five scenes, simulation only (--no-mesh --no-render), each to its end, and the
# naive baseline (tests/examples/naive.rs: the same physics and time-step rule, no neighbour
# lists, two plain cell scans per step) on the same scenes in the same run, so that the
# ratio holds on a noisy machine. Prints per scene: simulated seconds per wall second, ms per
# step, CPU ms per step, steps and the bound that set dt (from run.json), for ooze and for the
# naive code.
#
# usage: scripts/bench_paper.sh [--until T] [--threads N] [--out DIR] [--no-naive] [SCENE...]
#        scripts/bench_paper.sh --scaling "0.25 0.5 1 2 4" [--until T] [SCENE]
#   SCENE: names under scenes/ (default: sphere_drop_a sphere_drop_b sphere_drop_c bunny_a
#   bunny_b); --until stops every run at T simulated seconds (a smoke: --until 0.04, one
#   frame). --scaling runs the first scene (default sphere_drop_b) at each particle-count
#   multiplier (default until 0.1 s) and fits steps and wall time against N (docs/tradeoff.md,
#   "How cost grows").
set -euo pipefail
cd "$(dirname "$0")/.."
until_arg=() threads=2 out=out/bench_paper naive=1 scenes=() scaling=""
while [ $# -gt 0 ]; do
  case "$1" in
    --until) until_arg=(--until "$2"); shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --no-naive) naive=0; shift ;;
    --scaling) scaling=$2; shift 2 ;;
    -*) echo "bench_paper.sh: unknown option $1" >&2; exit 2 ;;
    *) scenes+=("$1"); shift ;;
  esac
done
target=${CARGO_TARGET_DIR:-target}
cargo build --release -q -p ooze-cli
if [ -n "$scaling" ]; then
  s=${scenes[0]:-sphere_drop_b}
  [ ${#until_arg[@]} -gt 0 ] || until_arg=(--until 0.1)
  for r in $scaling; do
    mkdir -p "$out/scaling_$s/$r"
    # CPU seconds (user + system) as well as wall: on a shared machine the wall time
    # measures the load, the CPU time the work.
    /usr/bin/time -f "%U %S" -o "$out/scaling_$s/$r/cpu.txt" \
      "$target/release/ooze" run "scenes/$s.toml" --no-mesh --no-render --quiet --force --threads "$threads" \
      --resolution "$r" --out "$out/scaling_$s/$r" "${until_arg[@]}" >/dev/null
  done
  python3 - "$out/scaling_$s" $scaling <<'PY'
import json, math, sys
rows = [json.load(open(f"{sys.argv[1]}/{r}/run.json")) for r in sys.argv[2:]]
cpu = [sum(map(float, open(f"{sys.argv[1]}/{r}/cpu.txt").read().split()[-2:])) for r in sys.argv[2:]]
print(f"{'resolution':>10} {'particles':>9} {'steps':>7} {'wall_s':>8} {'ms/step':>8} {'cpu_s':>8} {'cpu_ms/step':>11}  dt set by")
for r, j, c in zip(sys.argv[2:], rows, cpu):
    print(f"{r:>10} {j['particles']:>9} {j['steps']:>7} {j['wall_time_s']:>8.2f} "
          f"{1e3 * j['wall_time_s'] / j['steps']:>8.2f} {c:>8.2f} {1e3 * c / j['steps']:>11.2f}  {j['dt']['dominant']}")
def slope(ys):
    xs = [math.log(j["particles"]) for j in rows]
    ys = [math.log(y) for y in ys]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)
print(f"fits: steps ~ N^{slope([j['steps'] for j in rows]):.3f}, "
      f"wall ~ N^{slope([j['wall_time_s'] for j in rows]):.3f}, cpu ~ N^{slope(cpu):.3f}, "
      f"cpu per step ~ N^{slope([c / j['steps'] for j, c in zip(rows, cpu)]):.3f}")
PY
  exit 0
fi
[ ${#scenes[@]} -gt 0 ] || scenes=(sphere_drop_a sphere_drop_b sphere_drop_c bunny_a bunny_b)
[ "$naive" = 0 ] || cargo build --release -q -p ooze-tests --example naive
mkdir -p "$out"
# cpu_ms/step: CPU seconds (user + system, the whole process) per step; on a shared machine
# the wall time measures the load, the CPU time the work.
printf '%-14s %-6s %9s %12s %10s %11s %8s %s\n' scene code particles "sim_s/wall_s" ms/step cpu_ms/step steps "dt set by"
cpu_of() { awk '{print $(NF-1) + $NF}' "$1"; }
for s in "${scenes[@]}"; do
  scene=scenes/$s.toml
  [ -f "$scene" ] || { echo "bench_paper.sh: no scene $scene" >&2; exit 2; }
  mkdir -p "$out/$s"
  /usr/bin/time -f "%U %S" -o "$out/$s.cpu" \
    "$target/release/ooze" run "$scene" --no-mesh --no-render --quiet --force --threads "$threads" \
    --out "$out/$s" "${until_arg[@]}" >/dev/null
  python3 - "$out/$s/run.json" "$s" "$(cpu_of "$out/$s.cpu")" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
if r.get("error"):
    sys.exit(f"{sys.argv[2]}: the run stopped: {r['error']}")
steps, wall, t = r["steps"], r["wall_time_s"], r["simulated_time"]
cpu = float(sys.argv[3])
by = ", ".join(f"{k} {v}" for k, v in sorted(r["dt"]["limited_by"].items(), key=lambda kv: -kv[1]))
print(f"{sys.argv[2]:<14} {'ooze':<6} {r['particles']:>9} {t / wall:>12.3f} {1e3 * wall / steps:>10.3f} "
      f"{1e3 * cpu / steps:>11.3f} {steps:>8} {by}")
PY
  if [ "$naive" = 1 ]; then
    line=$(RAYON_NUM_THREADS=$threads /usr/bin/time -f "%U %S" -o "$out/$s.naive.cpu" \
      "$target/release/examples/naive" "$scene" "${until_arg[@]}")
    # particles N steps S wall_s W ms_per_step M sim_s_per_wall_s R dominant D
    read -r -a f <<<"$line"
    cpu_ms=$(awk -v c="$(cpu_of "$out/$s.naive.cpu")" -v n="${f[3]}" 'BEGIN { printf "%.3f", 1e3 * c / n }')
    printf '%-14s %-6s %9s %12.3f %10.3f %11s %8s %s\n' "$s" naive "${f[1]}" "${f[9]}" "${f[7]}" "$cpu_ms" "${f[3]}" "${f[11]}"
  fi
done
