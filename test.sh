#!/usr/bin/env bash
# Run the whole suite (venv side and real-YADE side); arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")"
export MPLBACKEND=Agg PYVISTA_OFF_SCREEN=true
exec .venv/bin/python -m pytest "$@"
