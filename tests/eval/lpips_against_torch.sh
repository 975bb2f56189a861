#!/usr/bin/env bash
# ctest eval/LpipsAgainstTorch: lpips_against_torch.py with the worker environment's python (torch), or exit 77
# (ctest's SKIP_RETURN_CODE) where cluster/install-worker.sh has not made it. Usage: VENV SATSPLAT_EXE WORKER_DIR.
set -euo pipefail
venv="$1" exe="$2" worker_dir="$3"
if [ ! -x "$venv/bin/python" ] || [ ! -f "$venv/satsplat-requirements.sha256" ]; then
  echo "worker environment $venv is absent or incomplete (cluster/install-worker.sh): skipped"
  exit 77
fi
work="$(mktemp -d "${TMPDIR:-/tmp}/satsplat_lpips_torch.XXXXXX")"
trap 'rm -rf "$work"' EXIT
PYTHONPATH="$worker_dir" "$venv/bin/python" "$(dirname "$0")/lpips_against_torch.py" "$exe" "$work"
