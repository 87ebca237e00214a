#!/usr/bin/env bash
# CI: the wheel works on its own. Build a wheel of this working tree, install it with its
# runtime dependencies (extras [all], from PyPI, at the pins of constraints/test.txt) into a
# fresh virtual environment, then, from an unrelated folder, run `cave check` and a short `cave run` on the bundled CAVE and demo log,
# which must come from inside the wheel (importlib.resources), not from this checkout.
#
#   .ci/wheel_check.sh            (PYTHON=python3.12 .ci/wheel_check.sh for another interpreter)
#
# The tree is copied first, so the build writes nothing (build/, *.egg-info) into the checkout.
# Prints "wheel check: ok" last; any failure exits non-zero with the step's output above it.
set -euo pipefail

repo="$(cd "$(dirname "$0")/.." && pwd)"
python="${PYTHON:-python3}"
work="$(mktemp -d "${TMPDIR:-/tmp}/cave-wheel-check.XXXXXX")"
trap 'rm -rf "$work"' EXIT

step() { echo "wheel check: $*"; }

step "copying the working tree"
mkdir "$work/src"
if git -C "$repo" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  # Tracked and untracked-but-not-ignored files, as they are now (deleted ones skipped).
  (cd "$repo" && git ls-files -z --cached --others --exclude-standard |
    while IFS= read -r -d '' f; do [ -e "$f" ] && printf '%s\0' "$f"; done |
    tar --null -T - -cf -) | tar -xf - -C "$work/src"
else
  cp -a "$repo/." "$work/src/"
  rm -rf "$work/src/build" "$work/src"/*.egg-info
fi

step "building the wheel"
"$python" -m pip wheel --quiet --no-deps -w "$work/dist" "$work/src"
wheels=("$work"/dist/cave_cluster-*.whl)
[ -f "${wheels[0]}" ] || { echo "wheel check: no cave_cluster wheel was built" >&2; exit 1; }
for member in cave/_bundled/walls.yaml cave/_bundled/demo_tracklog.jsonl cave/config/load.py cave/app/__init__.py \
    cave/files/jsonlines.py cave/geometry/poses.py cave/model/highlight.py cave/wire/protocol.py \
    cave/projectors/warpmap.py cave/frame/compose.py cave/study/tables.py tools/cli.py; do
  "$python" -c "import sys, zipfile; sys.exit('$member' not in zipfile.ZipFile(sys.argv[1]).namelist())" \
    "${wheels[0]}" || { echo "wheel check: the wheel lacks $member" >&2; exit 1; }
done

step "installing $(basename "${wheels[0]}")[all] into a fresh venv"
"$python" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet --disable-pip-version-check -c "$repo/constraints/test.txt" \
  "${wheels[0]}[all]"

# From an unrelated folder, with nothing of the checkout on the path.
mkdir "$work/elsewhere"
cd "$work/elsewhere"
unset PYTHONPATH PYTHONHOME PYTHONSTARTUP
venv_python="$work/venv/bin/python"
"$venv_python" - "$work/venv" "$repo" <<'EOF'
import sys
from pathlib import Path

import cave
from cave.config import default_config_path, demo_log_path

venv, repo = Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()
for what, path in (("cave", Path(cave.__file__)), ("walls.yaml", default_config_path()),
                   ("demo log", demo_log_path())):
    path = path.resolve()
    if venv not in path.parents or repo in path.parents:
        sys.exit(f"wheel check: {what} comes from {path}, not from the installed wheel")
    if not path.is_file():
        sys.exit(f"wheel check: {what} is missing at {path}")
EOF

step "cave check"
"$work/venv/bin/cave" check >"$work/check.txt" || { cat "$work/check.txt"; exit 1; }
grep -q "3 walls" "$work/check.txt" || { cat "$work/check.txt"; echo "wheel check: unexpected summary" >&2; exit 1; }

step "cave run --frames 20 --renderer null"
"$work/venv/bin/cave" run --frames 20 --renderer null --out "$work/out" >"$work/run.txt" 2>&1 ||
  { cat "$work/run.txt"; echo "wheel check: cave run failed" >&2; exit 1; }
[ -s "$work/out/stats.json" ] || { cat "$work/run.txt"; echo "wheel check: no $work/out/stats.json" >&2; exit 1; }

echo "wheel check: ok"
