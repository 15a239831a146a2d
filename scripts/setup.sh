#!/usr/bin/env bash
# Create .venv with Python 3.12 and install the project (editable) with its test tools.
# Idempotent: does nothing when .venv is already installed from the current pyproject.toml.
set -euo pipefail
cd "$(dirname "$0")/.."
stamp=.venv/.installed-$(sha1sum pyproject.toml | cut -c1-12)
if [ -f "$stamp" ] && [ -x .venv/bin/fsi ]; then
  exit 0
fi
py=""
for cand in python3.12 "$HOME/.pyenv/versions/3.12.1/bin/python" /root/.pyenv/versions/3.12.1/bin/python; do
  if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; assert sys.version_info[:2] == (3, 12)' 2>/dev/null; then
    py=$(command -v "$cand"); break
  fi
done
if [ -z "$py" ]; then
  echo "setup: Python 3.12 not found (the DOLFINx wheel needs 3.12; try pyenv install 3.12)" >&2
  exit 1
fi
echo "setup: creating .venv with $py"
"$py" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[dev]"
rm -f .venv/.installed-*
touch "$stamp"
echo "setup: done ($(.venv/bin/python -c 'import dolfinx_solver, dolfinx, numba; print("dolfinx", dolfinx.__version__, "numba", numba.__version__)'))"
