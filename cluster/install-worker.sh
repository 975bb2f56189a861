#!/usr/bin/env bash
# Creates the Python reference worker's virtual environment (workers/python, docs/formats.md, "The worker
# protocol", "Python worker") from the pinned workers/python/requirements.txt: .venv-worker/ at the repository
# root, or SATSPLAT_WORKER_VENV. Idempotent: an environment whose stamp holds the requirements' hash is kept as it
# is; any other is made anew. The stamp is written last, so an install that failed half-way (no network) leaves
# no stamp, and the tests labelled `worker` that need the environment report SKIPPED.
# Needs python3 >= 3.10 with its venv module (Debian: python3-venv) and access to the Python package index.
set -euo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${SATSPLAT_WORKER_VENV:-$root/.venv-worker}"
requirements="$root/workers/python/requirements.txt"
stamp="$venv/satsplat-requirements.sha256"
python="${PYTHON:-python3}"

hash="$(sha256sum "$requirements" | cut -d' ' -f1)"
# The worker's package is used from the source tree: a .pth file in the environment puts workers/python on its
# path, so that `.venv-worker/bin/python -m satsplat_worker` runs without PYTHONPATH.
link_package() {
  local site
  site="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
  echo "$root/workers/python" > "$site/satsplat_worker.pth"
}
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$hash" ]; then
  link_package
  echo "install-worker: $venv already holds the pinned requirements"
  exit 0
fi

if ! command -v "$python" >/dev/null 2>&1; then
  echo "install-worker: $python not found; install Python 3.10 or later (Debian: python3 python3-venv)" >&2
  exit 1
fi
if ! "$python" -c 'import sys, venv, ensurepip; sys.exit(sys.version_info < (3, 10))' 2>/dev/null; then
  echo "install-worker: $python is not Python >= 3.10 with the venv and ensurepip modules (Debian: python3-venv)" >&2
  exit 1
fi

echo "install-worker: creating $venv from $requirements"
rm -rf "$venv"
"$python" -m venv "$venv"
if ! "$venv/bin/python" -m pip install --disable-pip-version-check -q -r "$requirements"; then
  echo "install-worker: pip could not install $requirements in $venv (no access to the package index?)" >&2
  exit 1
fi
link_package
echo "$hash" > "$stamp"
echo "install-worker: $venv ready"
