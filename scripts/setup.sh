#!/usr/bin/env bash
# Installs what ooze's tests and pipeline need beyond Cargo. Idempotent: installs only
# what is missing; where it cannot (not root, no apt), says what to install and goes on.
set -uo pipefail

have() { command -v "$1" >/dev/null 2>&1; }
apt_updated=0
apt_install() { # apt_install PACKAGE...
  if [ "$(id -u)" -ne 0 ] || ! have apt-get; then
    echo "setup: not root or no apt-get; please install: $*" >&2
    return 1
  fi
  if [ "$apt_updated" -eq 0 ]; then
    DEBIAN_FRONTEND=noninteractive apt-get update -qq || return 1
    apt_updated=1
  fi
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
}

# POV-Ray: `ooze render`, and the rendering tests (OOZE_SKIP_POVRAY=1 skips those).
if have povray; then
  echo "setup: povray present ($(povray --version 2>&1 | grep -m1 -o 'POV-Ray [0-9.]*' || echo povray))"
else
  apt_install povray && echo "setup: installed povray" \
    || echo "setup: povray missing: apt-get install povray (or set OOZE_SKIP_POVRAY=1 to skip its tests)" >&2
fi
exit 0
