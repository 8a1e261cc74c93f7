#!/usr/bin/env bash
# Installs what ooze's tests and scripts use besides the Rust toolchain, where it can:
#   - POV-Ray (Debian package povray) for `ooze render` and its tests;
#   - admesh (Debian) and Python trimesh, the independent mesh checkers of the scripts;
#   - Python vtk (the library ParaView uses) and meshio, the readers that check ooze's
#     VTU/VTP/PVD files (tests/src/formats.rs, scripts/check_vtk.py);
#   - splashsurf 0.14.1 (cargo), the peer of scripts/bench_mesh.py and of the foreign-file
#     test; it builds for a few minutes, once (`--no-splashsurf` skips it).
# Idempotent: installs only what is missing. Without root or apt it says what is missing
# and goes on (tests that need a missing tool say so when they run).
set -uo pipefail

have() { command -v "$1" >/dev/null 2>&1; }

apt_packages=()
have povray || apt_packages+=(povray)
have admesh || apt_packages+=(admesh)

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

if have python3 && ! python3 -c "import trimesh" >/dev/null 2>&1; then
  echo "setup: installing trimesh (pip)"
  python3 -m pip install -q trimesh numpy >/dev/null 2>&1 || echo "setup: could not install trimesh" >&2
fi
if have python3 && ! python3 -c "import vtk, meshio" >/dev/null 2>&1; then
  echo "setup: installing vtk and meshio (pip)"
  python3 -m pip install -q vtk meshio numpy >/dev/null 2>&1 || echo "setup: could not install vtk, meshio" >&2
fi
# The peer for scripts/bench_mesh.py and tests/src/formats.rs (a few minutes to build).
if [ "${1:-}" != "--no-splashsurf" ] && ! have splashsurf; then
  if have cargo; then
    echo "setup: installing splashsurf 0.14.1 (cargo)"
    cargo install splashsurf --version 0.14.1 --locked >/dev/null 2>&1 || echo "setup: could not install splashsurf" >&2
  else
    echo "setup: missing splashsurf; install with: cargo install splashsurf --version 0.14.1 --locked" >&2
  fi
fi
exit 0
