#!/usr/bin/env bash
# Shows that a change left the outputs alone: builds `ooze` at a git revision (default:
# main) and from the working tree, runs a short run of each paper scene with both (meshes
# on, no pictures), and compares every particle frame and mesh byte for byte, and run.json
# with its wall-clock fields (wall_time_s, steps_per_s, frames_per_s) removed.
#
#   scripts/check_identical.sh [REV]            # REV: a commit, branch or tag (default main)
#   OOZE_BASE_BIN=path/to/ooze scripts/check_identical.sh   # a binary built already
#   UNTIL=0.1 THREADS=2 scripts/check_identical.sh fa0cec3
#
# Exit status 0 when every file is identical, 1 otherwise. Outputs go to out/identical/.
set -euo pipefail
cd "$(dirname "$0")/.."
rev="${1:-main}"
until="${UNTIL:-0.1}"
threads="${THREADS:-2}"
target="${CARGO_TARGET_DIR:-$PWD/target}"
out="$PWD/out/identical"
rm -rf "$out"
mkdir -p "$out"

if [[ -n "${OOZE_BASE_BIN:-}" ]]; then
    base_bin="$OOZE_BASE_BIN"
    echo "base: $base_bin"
else
    src="$(mktemp -d)/ooze-base"
    git worktree add --detach "$src" "$rev" >/dev/null
    trap 'git worktree remove --force "$src" >/dev/null 2>&1 || true' EXIT
    echo "base: $rev ($(git rev-parse --short "$rev")), building in $src"
    (cd "$src" && cargo build --release -p ooze-cli --quiet)
    base_bin="$out/ooze-base"
    cp "$target/release/ooze" "$base_bin"
fi
echo "new: the working tree ($(git rev-parse --short HEAD)$(git diff --quiet HEAD || echo ', with changes'))"
cargo build --release -p ooze-cli --quiet
new_bin="$out/ooze-new"
cp "$target/release/ooze" "$new_bin"

strip_times() {
    python3 - "$1" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
for k in ("wall_time_s", "steps_per_s", "frames_per_s"):
    r.pop(k, None)
print(json.dumps(r, indent=1, sort_keys=True))
PY
}

status=0
files=0
for scene in sphere_drop_a sphere_drop_b sphere_drop_c bunny_a bunny_b; do
    for which in base new; do
        bin="$out/ooze-$which"
        [[ $which == base ]] && bin="$base_bin"
        "$bin" run "scenes/$scene.toml" --out "$out/$which/$scene" --until "$until" \
            --threads "$threads" --no-render --set mesh.enabled=true --quiet
    done
    a="$out/base/$scene"
    b="$out/new/$scene"
    list_a="$(cd "$a" && find particles meshes -type f | sort)"
    list_b="$(cd "$b" && find particles meshes -type f | sort)"
    if [[ "$list_a" != "$list_b" ]]; then
        echo "DIFFER $scene: not the same files"
        diff <(echo "$list_a") <(echo "$list_b") || true
        status=1
        continue
    fi
    n=0
    for f in $list_a; do
        n=$((n + 1))
        if ! cmp -s "$a/$f" "$b/$f"; then
            echo "DIFFER $scene/$f"
            status=1
        fi
    done
    files=$((files + n))
    if ! diff -q <(strip_times "$a/run.json") <(strip_times "$b/run.json") >/dev/null; then
        echo "DIFFER $scene/run.json (wall-clock fields removed)"
        status=1
    fi
    echo "$scene: $n frame and mesh files compared, and run.json"
done
if [[ $status == 0 ]]; then
    echo "IDENTICAL: $files files and 5 run.json (until $until s, $threads threads)"
else
    echo "NOT IDENTICAL (see DIFFER lines)"
fi
exit $status
