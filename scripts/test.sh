#!/usr/bin/env bash
# Set up if needed, then run the default test suite (what CI runs). Extra args go to pytest;
# the slow validation runs: scripts/test.sh -m slow
set -euo pipefail
cd "$(dirname "$0")/.."
# threaded OpenBLAS is very slow on small numpy products here (7.8 ms vs 0.06 ms)
export OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1}
bash scripts/setup.sh
.venv/bin/ruff check .
.venv/bin/ruff format --check . >/dev/null || { .venv/bin/ruff format --check .; echo "ruff format: run .venv/bin/ruff format ."; exit 1; }
exec .venv/bin/python -m pytest -q -p no:cacheprovider "$@"
