#!/usr/bin/env bash
# Installs what ooze's tests and scripts use besides the Rust toolchain, where it can:
#   - POV-Ray (Debian package povray) for `ooze render` and its tests;
#   - admesh (Debian) and Python trimesh, the independent mesh checkers of the scripts;
#   - Python vtk (the library ParaView uses) and meshio, the readers that check ooze's
#     VTU/VTP/PVD files (tests/src/formats.rs, scripts/check_vtk.py);
#   - splashsurf 0.14.1 (cargo), the peer of scripts/bench_mesh.py and of the foreign-file
#     test; it builds for a few minutes, once (`--no-splashsurf` skips it);
#   - with --fuzz: cargo-fuzz (cargo), for scripts/fuzz.sh (needs a nightly toolchain).
# Idempotent: installs only what is missing. Outside CI, without root or apt it says what is
# missing and goes on (the tests that need a missing tool then say so). Under CI=true any
# tool that is still missing at the end makes it exit 1: CI never runs without its checkers.
set -uo pipefail

have() { command -v "$1" >/dev/null 2>&1; }
failed=()

apt_packages=()
have povray || apt_packages+=(povray)
have admesh || apt_packages+=(admesh)
# GNU time: scripts/bench_paper.sh records each run's CPU seconds with /usr/bin/time.
[ -x /usr/bin/time ] || apt_packages+=(time)

if [ ${#apt_packages[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && have apt-get; then
    echo "setup: installing ${apt_packages[*]} (apt)"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null 2>&1 || echo "setup: apt-get update failed" >&2
    apt-get install -y -qq --no-install-recommends "${apt_packages[@]}" >/dev/null 2>&1 \
      || echo "setup: could not install ${apt_packages[*]}" >&2
  else
    echo "setup: missing ${apt_packages[*]}; install with: sudo apt-get install ${apt_packages[*]}" >&2
  fi
fi
have povray || failed+=(povray)
have admesh || failed+=(admesh)

if have python3 && ! python3 -c "import trimesh" >/dev/null 2>&1; then
  echo "setup: installing trimesh (pip)"
  python3 -m pip install -q trimesh numpy >/dev/null 2>&1 || echo "setup: could not install trimesh" >&2
fi
python3 -c "import trimesh" >/dev/null 2>&1 || failed+=(python3-trimesh)
if have python3 && ! python3 -c "import vtk, meshio" >/dev/null 2>&1; then
  echo "setup: installing vtk and meshio (pip)"
  python3 -m pip install -q vtk meshio numpy >/dev/null 2>&1 || echo "setup: could not install vtk, meshio" >&2
fi
python3 -c "import vtk, meshio" >/dev/null 2>&1 || failed+=(python3-vtk-meshio)

# The peer for scripts/bench_mesh.py and tests/src/formats.rs (a few minutes to build).
if [ "${1:-}" != "--no-splashsurf" ]; then
  if ! have splashsurf; then
    if have cargo; then
      echo "setup: installing splashsurf 0.14.1 (cargo)"
      cargo install splashsurf --version 0.14.1 --locked >/dev/null 2>&1 || echo "setup: could not install splashsurf" >&2
    else
      echo "setup: missing splashsurf; install with: cargo install splashsurf --version 0.14.1 --locked" >&2
    fi
  fi
  have splashsurf || failed+=(splashsurf)
fi
# The fuzzer driver for scripts/fuzz.sh, only when asked: scripts/setup.sh --fuzz
if [ "${1:-}" = "--fuzz" ] && ! cargo fuzz --version >/dev/null 2>&1; then
  if have cargo; then
    echo "setup: installing cargo-fuzz (cargo)"
    cargo install cargo-fuzz --locked >/dev/null 2>&1 || echo "setup: could not install cargo-fuzz" >&2
  else
    echo "setup: missing cargo-fuzz; install with: cargo install cargo-fuzz" >&2
  fi
  cargo fuzz --version >/dev/null 2>&1 || failed+=(cargo-fuzz)
fi

if [ ${#failed[@]} -gt 0 ]; then
  echo "setup: still missing: ${failed[*]}" >&2
  if [ "${CI:-}" = true ]; then
    echo "setup: CI=true and an independent checker is missing: failing" >&2
    exit 1
  fi
fi
exit 0
