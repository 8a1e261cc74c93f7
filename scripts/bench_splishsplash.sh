#!/usr/bin/env bash
# The peer measurement of issues 10 and 11, reproducible on the machine at hand:
# SPlisHSPlasH (the field's reference SPH code, run as a separate program, never linked
# into ooze) on an elastic sphere drop of ~2,630 particles (Becker et al. 2009
# elasticity, scripts/peer/elastic_sphere.json) with its weakly compressible (WCSPH) and
# its divergence-free (DFSPH) pressure solver.
#
# What it does:
#   1. gets SPlisHSPlasH at a pinned commit (a network clone when github.com answers,
#      otherwise a local clone: --src DIR / SPH_SRC, or a mirror, --mirror DIR / SPH_MIRROR),
#      with the four libraries its CMake build clones (CompactNSearch, Discregrid,
#      GenericParameters, PositionBasedDynamics) redirected to the same mirror when offline;
#   2. builds SPHSimulator in Release with OpenMP into an ignored folder (out/peer/ by
#      default), at `nice -n 19` and -j2 (the first build takes 20-40 min on 2 cores);
#   3. runs the scene with OMP_NUM_THREADS=2 (--threads) to t = 2 s (--until), WCSPH and
#      DFSPH alternated, --rounds times, headless (--no-gui), with no particle output, and
#      prints per solver: particles, steps, mean dt, wall s, wall s per simulated s, ms per
#      step, and for DFSPH the mean density and divergence iterations per step.
#
# Not part of CI (far too long). Needs cmake, g++, pkg-config and the X11/GL/dbus headers
# the simulator's (unused) GUI links against; as root with apt it installs what is missing.
set -euo pipefail

usage() {
  cat <<'EOF'
usage: scripts/bench_splishsplash.sh [options]

  --src DIR       a local SPlisHSPlasH git repository (bare or not) to clone from when
                  github.com cannot be reached (env SPH_SRC)
  --mirror DIR    a folder of local git mirrors, laid out as DIR/<Owner>+<Name>/repo,
                  DIR/<Name>.git or DIR/<Name> (env SPH_MIRROR; default /work/.mirror when
                  it exists). Used for SPlisHSPlasH itself when --src is not given, and for
                  the four libraries its build clones, when offline
  --dir DIR       work folder: source, build, logs (env SPH_DIR; default out/peer in the
                  repo, which git ignores)
  --threads N     OMP_NUM_THREADS for the runs (default 2)
  --until T       simulated seconds per run (default 2)
  --rounds N      rounds of WCSPH then DFSPH (default 1)
  --solvers LIST  solvers to run, in order, e.g. "dfsph wcsph" (default "wcsph dfsph")
  --scene FILE    the scene (default scripts/peer/elastic_sphere.json)
  --wait-policy P OMP_WAIT_POLICY for the runs (default passive; env OMP_WAIT_POLICY wins).
                  On a shared 2-core machine libgomp's default busy-waiting at its barriers
                  made a 2-thread step 6-12x slower (197 against 16 ms at load 5); "active"
                  or "default" (libgomp's own, unset) for a quiet machine
  --ooze BIN      also run this ooze binary on scenes/sphere_drop_b.toml (weakly
                  compressible and divergence_free, --threads N, to the scene's end) in the
                  same alternation, for the comparison in the same window
  --build-only    fetch and build, run nothing
  --no-build      run with the simulator already built in --dir
  -h, --help      this text

Prints per run: particles, steps, mean dt, wall s, wall s per simulated s, ms per step
(wall / steps), and for DFSPH the mean density / divergence iterations per step (from the
simulator's average counters). Logs: DIR/runs/<solver>_<round>/.
EOF
}

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/.." && pwd)

# The pinned peer: SPlisHSPlasH 2.16.0 (version.txt 2.16.0; master of 2025-11-28, the
# commit of the 2.16.0 changelog entry).
SPH_URL=https://github.com/InteractiveComputerGraphics/SPlisHSPlasH.git
SPH_COMMIT=c5a063ddd33d0172ce951f412fec769929ff57ee
SPH_VERSION=2.16.0
DEPS=(CompactNSearch Discregrid GenericParameters PositionBasedDynamics)

src_opt=${SPH_SRC:-}
mirror=${SPH_MIRROR:-}
[ -z "$mirror" ] && [ -d /work/.mirror ] && mirror=/work/.mirror
dir=${SPH_DIR:-$repo/out/peer}
threads=2
until_t=2
rounds=1
solvers="wcsph dfsph"
scene=$repo/scripts/peer/elastic_sphere.json
do_build=1
do_run=1
wait_policy=${OMP_WAIT_POLICY:-passive}
ooze_bin=""

while [ $# -gt 0 ]; do
  case "$1" in
    --src) src_opt=$2; shift 2 ;;
    --mirror) mirror=$2; shift 2 ;;
    --dir) dir=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --until) until_t=$2; shift 2 ;;
    --rounds) rounds=$2; shift 2 ;;
    --solvers) solvers=$2; shift 2 ;;
    --scene) scene=$2; shift 2 ;;
    --wait-policy) wait_policy=$2; shift 2 ;;
    --ooze) ooze_bin=$2; shift 2 ;;
    --build-only) do_run=0; shift ;;
    --no-build) do_build=0; shift ;;
    -h|--help) usage; exit 0 ;;
    *) echo "bench_splishsplash: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done

mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
src=$dir/src
build=$dir/build
bin=$src/bin/SPHSimulator

have() { command -v "$1" >/dev/null 2>&1; }
log() { echo "bench_splishsplash: $*" >&2; }

# A local mirror of InteractiveComputerGraphics/<name>, or nothing.
mirror_of() {
  local name=$1 d
  [ -n "$mirror" ] || return 1
  for d in "$mirror/InteractiveComputerGraphics+$name/repo" "$mirror/$name.git" "$mirror/$name"; do
    if [ -d "$d" ] && git -C "$d" rev-parse --git-dir >/dev/null 2>&1; then
      echo "$d"; return 0
    fi
  done
  return 1
}

install_tools() {
  # Debian packages, only where the tool or header is missing (as scripts/setup.sh does).
  local pkgs=()
  have cmake || pkgs+=(cmake)
  have g++ || pkgs+=(g++)
  have make || pkgs+=(make)
  have pkg-config || pkgs+=(pkg-config)
  [ -x /usr/bin/time ] || pkgs+=(time)
  [ -e /usr/include/X11/Xlib.h ] || pkgs+=(libx11-dev)
  [ -e /usr/include/X11/extensions/Xrandr.h ] || pkgs+=(libxrandr-dev)
  [ -e /usr/include/X11/extensions/Xinerama.h ] || pkgs+=(libxinerama-dev)
  [ -e /usr/include/X11/Xcursor/Xcursor.h ] || pkgs+=(libxcursor-dev)
  [ -e /usr/include/X11/extensions/XInput2.h ] || pkgs+=(libxi-dev)
  [ -e /usr/include/X11/extensions/Xext.h ] || pkgs+=(libxext-dev)
  [ -e /usr/include/GL/gl.h ] || pkgs+=(libgl-dev)
  pkg-config --exists dbus-1 2>/dev/null || pkgs+=(libdbus-1-dev)
  if [ ${#pkgs[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ] && have apt-get; then
      log "installing ${pkgs[*]} (apt)"
      export DEBIAN_FRONTEND=noninteractive
      apt-get update -qq >/dev/null 2>&1 || log "apt-get update failed"
      apt-get install -y -qq --no-install-recommends "${pkgs[@]}" >/dev/null 2>&1 \
        || { log "could not install ${pkgs[*]}"; exit 1; }
    else
      log "missing ${pkgs[*]}; install with: sudo apt-get install ${pkgs[*]}"; exit 1
    fi
  fi
}

fetch_source() {
  if [ -d "$src/.git" ] && [ "$(git -C "$src" rev-parse HEAD)" = "$SPH_COMMIT" ]; then
    return 0
  fi
  rm -rf "$src"
  local from=""
  if [ -n "$src_opt" ]; then
    from=$src_opt
  elif timeout 20 git ls-remote "$SPH_URL" HEAD >/dev/null 2>&1; then
    from=$SPH_URL
  elif from=$(mirror_of SPlisHSPlasH); then
    :
  else
    log "github.com cannot be reached and no local source was given (--src DIR or --mirror DIR)"
    exit 1
  fi
  log "cloning SPlisHSPlasH $SPH_VERSION ($SPH_COMMIT) from $from"
  git clone -q --no-checkout "$from" "$src"
  git -C "$src" -c advice.detachedHead=false checkout -q "$SPH_COMMIT" \
    || { log "$from does not hold commit $SPH_COMMIT"; exit 1; }
  echo "$from" > "$dir/source.txt"
}

# Offline, the libraries that CMake's ExternalProject clones from github.com are redirected
# to the mirror (git's url.<local>.insteadOf through GIT_CONFIG_*; the peer's files are not
# touched for this). A pinned library commit the mirror lacks is replaced, in the peer's
# own CMake file of this checkout only, by the mirror's newest commit, and said.
redirect_deps() {
  : > "$dir/deps.txt"
  if timeout 20 git ls-remote "$SPH_URL" HEAD >/dev/null 2>&1; then
    echo "all libraries from github.com at the commits SPlisHSPlasH pins" >> "$dir/deps.txt"
    return 0
  fi
  # Start from the pristine checkout (a rerun must not see its own substitutions).
  git -C "$src" checkout -q -- CMake Simulator
  local n=0 name local_repo pinned file
  for name in "${DEPS[@]}"; do
    local_repo=$(mirror_of "$name") || { log "offline and no mirror of $name under '${mirror}'"; exit 1; }
    export "GIT_CONFIG_KEY_$n=url.$local_repo.insteadOf"
    export "GIT_CONFIG_VALUE_$n=https://github.com/InteractiveComputerGraphics/$name.git"
    n=$((n + 1))
    file=$(grep -l "InteractiveComputerGraphics/$name.git" "$src"/CMake/*.cmake | head -1)
    pinned=$(grep -A1 "InteractiveComputerGraphics/$name.git" "$file" | sed -n 's/.*GIT_TAG "\([0-9a-f]*\)".*/\1/p')
    if git -C "$local_repo" cat-file -e "$pinned^{commit}" 2>/dev/null; then
      echo "$name $pinned (pinned) from $local_repo" >> "$dir/deps.txt"
    else
      local head
      head=$(git -C "$local_repo" rev-parse HEAD)
      sed -i "s/$pinned/$head/" "$file"
      echo "$name $head INSTEAD OF the pinned $pinned (not in $local_repo; its date: $(git -C "$local_repo" log -1 --format=%cs HEAD))" >> "$dir/deps.txt"
      log "WARNING: $name's pinned commit $pinned is not in $local_repo; using its newest, $head"
      if [ "$name" = CompactNSearch ]; then compat_old_compactnsearch; fi
    fi
  done
  export GIT_CONFIG_COUNT=$n
}

# CompactNSearch before 2025 has no NeighborhoodSearch::reset(), which 2.16's
# SimulatorBase::reset() calls. That function runs only from the GUI (its reset button and
# its solver/elasticity change callbacks), never in a --no-gui run, so the call is dropped
# from this checkout's copy (the only edit to the peer's sources), and said.
compat_old_compactnsearch() {
  local f=$src/Simulator/SimulatorBase.cpp
  if grep -q 'getNeighborhoodSearch()->reset();' "$f"; then
    sed -i 's|^\(\s*\)Simulation::getCurrent()->getNeighborhoodSearch()->reset();|\1// (bench_splishsplash.sh: dropped, the older CompactNSearch has no reset(); GUI-only path)|' "$f"
    echo "patch: Simulator/SimulatorBase.cpp, SimulatorBase::reset() (GUI-only): the call getNeighborhoodSearch()->reset() dropped (absent from the older CompactNSearch)" >> "$dir/deps.txt"
    log "WARNING: dropped the GUI-only NeighborhoodSearch::reset() call (older CompactNSearch)"
  fi
}

build_peer() {
  install_tools
  fetch_source
  redirect_deps
  local t0 t1
  t0=$(date +%s)
  log "configuring in $build"
  nice -n 19 cmake -S "$src" -B "$build" -DCMAKE_BUILD_TYPE=Release -DUSE_OpenMP=ON \
    -DUSE_PYTHON_BINDINGS=OFF -DUSE_EMBEDDED_PYTHON=OFF -DUSE_DOUBLE_PRECISION=OFF \
    > "$dir/configure.log" 2>&1 || { tail -30 "$dir/configure.log" >&2; exit 1; }
  grep -q "OpenMP_CXX" "$build/CMakeCache.txt" || log "WARNING: OpenMP not found by CMake"
  log "building SPHSimulator (nice -n 19, -j2; log: $dir/build.log)"
  nice -n 19 cmake --build "$build" --target SPHSimulator -j2 > "$dir/build.log" 2>&1 \
    || { tail -40 "$dir/build.log" >&2; exit 1; }
  t1=$(date +%s)
  echo "$((t1 - t0))" > "$dir/build_seconds.txt"
  log "built $bin in $((t1 - t0)) s"
}

# The simulator's end-of-run averages and sums (Utilities::Counting / Timing) are in its log.
avg() { grep -a "Average number: $1:" "$2" | tail -1 | awk -F': ' '{print $NF}'; }
sum() { grep -a "Total number: $1:" "$2" | tail -1 | awk -F': ' '{print $NF}'; }
time_sum() { grep -a "Time sum: $1:" "$2" | tail -1 | awk -F': ' '{print $NF}' | awk '{print $1}'; }

run_one() {
  local solver=$1 round=$2 method out logf t0 t1
  case "$solver" in
    wcsph) method=0 ;;   # doc/file_format.md, simulationMethod: 0 WCSPH, 4 DFSPH
    dfsph) method=4 ;;
    *) log "unknown solver $solver (wcsph, dfsph)"; exit 2 ;;
  esac
  out=$dir/runs/${solver}_$round
  rm -rf "$out"; mkdir -p "$out"
  # The scene with its solver and the peer's data folder filled in. (--param would switch
  # the solver after the scene's solver block has been read, losing its parameters.)
  sed -e "s|@SPH_DATA@|$src/data|g" \
      -e "s|\"simulationMethod\": *[0-9]*|\"simulationMethod\": $method|" "$scene" > "$out/scene.json"
  local envs=(OMP_NUM_THREADS="$threads")
  [ "$wait_policy" = default ] || envs+=(OMP_WAIT_POLICY="$wait_policy")
  t0=$(date +%s.%N)
  env -u OMP_WAIT_POLICY "${envs[@]}" "${timer[@]}" -o "$out/cpu.txt" \
    "$bin" --no-gui --no-initial-pause --no-cache \
    --stopAt "$until_t" --output-dir "$out" "$out/scene.json" > "$out/stdout.txt" 2>&1 \
    || { tail -20 "$out/stdout.txt" >&2; log "$solver run failed"; exit 1; }
  t1=$(date +%s.%N)
  logf=$out/stdout.txt
  local particles dt_mean sim_t steps wall step_ms dit vit cpu
  cpu=$(tail -1 "$out/cpu.txt" 2>/dev/null || true)
  particles=$(grep -a -m1 "Number of fluid particles:" "$logf" | grep -oE "[0-9]+ *$" | tr -d ' ' || true)
  dt_mean=$(avg "Time step size" "$logf")
  sim_t=$(sum "Time step size" "$logf")
  step_ms=$(time_sum "SimStep" "$logf")
  [ -n "$dt_mean" ] && [ -n "$sim_t" ] && [ -n "$step_ms" ] \
    || { log "no end-of-run statistics in $logf"; exit 1; }
  wall=$(echo "$t1 - $t0" | bc -l)
  steps=$(awk -v s="$sim_t" -v d="$dt_mean" 'BEGIN{printf "%d", s / d + 0.5}')
  dit=""; vit=""
  if [ "$solver" = dfsph ]; then
    dit=$(avg "DFSPH - iterations" "$logf")
    vit=$(avg "DFSPH - iterationsV" "$logf")
  fi
  # "steps wall" is the simulator's own SimStep timer summed (the time steps, without the
  # scene loading and boundary volume-map set-up); "process" is the whole process.
  awk -v s="$solver" -v r="$round" -v p="${particles:-?}" -v n="$steps" -v dt="$dt_mean" \
      -v t="$sim_t" -v w="$wall" -v sw="$step_ms" -v di="$dit" -v vi="$vit" -v cpu="$cpu" 'BEGIN{
    sw /= 1000
    line = sprintf("%-5s round %s: particles %s, steps %d, mean dt %.3f ms, simulated %.3f s, steps wall %.2f s = %.3f wall s / simulated s, %.3f ms/step; process wall %.2f s = %.3f wall s / simulated s",
                   s, r, p, n, dt * 1000, t, sw, sw / t, sw * 1000 / n, w, w / t)
    if (di != "") line = line sprintf("; density iterations %.2f, divergence iterations %.2f per step", di, vi)
    if (cpu != "") line = line sprintf("; process CPU %s s", cpu)
    print line }' | tee -a "$dir/results.txt"
}

# ooze on its own sphere drop (the comparison of issues 10 and 11), from its run.json.
run_ooze() {
  local pressure=$1 round=$2 out
  out=$dir/runs/ooze_${pressure}_$round
  rm -rf "$out"
  (cd "$repo" && "${timer[@]}" -o "$dir/runs/ooze_${pressure}_$round.cpu" "$ooze_bin" run \
     scenes/sphere_drop_b.toml --no-mesh --no-render --quiet --force --threads "$threads" \
     --out "$out" --set "solver.pressure=\"$pressure\"" > /dev/null 2>&1) \
    || { log "ooze ($pressure) failed"; exit 1; }
  python3 - "$out/run.json" "$pressure" "$round" "$(tail -1 "$dir/runs/ooze_${pressure}_$round.cpu" 2>/dev/null)" <<'PY' | tee -a "$dir/results.txt"
import json, sys
d = json.load(open(sys.argv[1]))
w, n, t = d["wall_time_s"], d["steps"], d["simulated_time"]
cpu = f"; process CPU {sys.argv[4]} s" if sys.argv[4] else ""
print(f"ooze {sys.argv[2]} round {sys.argv[3]}: particles {d['particles']}, steps {n}, "
      f"mean dt {t / n * 1000:.3f} ms, simulated {t:.3f} s, wall {w:.2f} s = "
      f"{w / t:.3f} wall s / simulated s, {w * 1000 / n:.3f} ms/step{cpu}")
PY
}

if [ "$do_build" = 1 ]; then
  if [ -x "$bin" ] && [ -d "$src/.git" ] && [ "$(git -C "$src" rev-parse HEAD)" = "$SPH_COMMIT" ] \
     && [ -f "$dir/build_seconds.txt" ]; then
    log "SPHSimulator $SPH_VERSION already built in $dir ($(cat "$dir/build_seconds.txt") s); rebuild: rm -rf $dir"
  else
    build_peer
  fi
fi
[ "$do_run" = 1 ] || exit 0
[ -x "$bin" ] || { log "no simulator at $bin (run without --no-build first)"; exit 1; }
have bc || { log "needs bc"; exit 1; }
# CPU seconds (user + sys) of each run: GNU time (Debian package time).
[ -x /usr/bin/time ] || { log "needs GNU time at /usr/bin/time (apt-get install time)"; exit 1; }
timer=(/usr/bin/time -f "%U %S")
if [ -n "$ooze_bin" ]; then
  ooze_bin=$(cd "$(dirname "$ooze_bin")" && pwd)/$(basename "$ooze_bin")
  [ -x "$ooze_bin" ] || { log "no ooze binary at $ooze_bin"; exit 1; }
fi

echo "# SPlisHSPlasH $SPH_VERSION ($SPH_COMMIT), $(basename "$scene"), OMP_NUM_THREADS=$threads, OMP_WAIT_POLICY=$wait_policy, to t = $until_t s" | tee -a "$dir/results.txt"
echo "# $(lscpu 2>/dev/null | sed -n 's/^Model name: *//p' | head -1), $(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%FT%TZ)" | tee -a "$dir/results.txt"
for r in $(seq 1 "$rounds"); do
  for s in $solvers; do
    run_one "$s" "$r"
    if [ -n "$ooze_bin" ]; then
      case "$s" in
        wcsph) run_ooze weakly_compressible "$r" ;;
        dfsph) run_ooze divergence_free "$r" ;;
      esac
    fi
  done
  echo "# after round $r: load $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$dir/results.txt"
done
