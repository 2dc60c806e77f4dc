#!/usr/bin/env bash
# Re-resolve the dependencies (runtime, test and dask extras) at their newest versions in a
# throw-away virtual environment and write them, pinned, to constraints.txt. The Dockerfile and
# .ci/run install with `-c constraints.txt`, so images and CI runs get exactly these versions
# until this script is run again (then run the tests and scripts/docker-smoke.sh, and commit).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
python3 -m venv "$TMP/venv"
"$TMP/venv/bin/pip" install -q "$ROOT[test,dask]"
{
    echo "# Pinned versions of every dependency (runtime, test, dask), resolved on $(date -u +%Y-%m-%d) with"
    echo "# $("$TMP/venv/bin/python" --version). Used as pip constraints by the Dockerfile and .ci/run;"
    echo "# regenerate with scripts/update-constraints.sh. pyproject.toml keeps the ranges the code supports."
    "$TMP/venv/bin/pip" freeze --exclude dropperlife
} > "$ROOT/constraints.txt"
echo "wrote $ROOT/constraints.txt ($(grep -vc '^#' "$ROOT/constraints.txt") packages)"
