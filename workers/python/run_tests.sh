#!/usr/bin/env bash
# The Python worker's tests (ctest: worker/python, label worker) with the worker environment's python.
# Usage: run_tests.sh VENV. Exits 77 (ctest's SKIP_RETURN_CODE: reported as skipped) when VENV has no stamp of
# a complete install (cluster/install-worker.sh writes it last), so a machine without the environment skips them.
set -euo pipefail
venv="$1"
here="$(cd "$(dirname "$0")" && pwd)"
if [ ! -x "$venv/bin/python" ] || [ ! -f "$venv/satsplat-requirements.sha256" ]; then
  echo "worker environment $venv is absent or incomplete (cluster/install-worker.sh): skipped"
  exit 77
fi
cd "$here"
exec "$venv/bin/python" -m pytest -q -p no:cacheprovider tests
