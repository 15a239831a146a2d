#!/usr/bin/env bash
# Set up if needed, then run the default scene (2D dam break, paper section 4.2 tank) end to end.
# Extra arguments go to `fsi run`, e.g. scripts/run-default.sh --dp 0.005 --t-end 2
set -euo pipefail
cd "$(dirname "$0")/.."
# threaded OpenBLAS is very slow on small numpy products here (7.8 ms vs 0.06 ms)
export OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1}
bash scripts/setup.sh
exec .venv/bin/fsi run dam-break --out results/dam-break "$@"
