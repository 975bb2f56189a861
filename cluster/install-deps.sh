#!/usr/bin/env bash
# Installs every Debian 12 package that satsplat's build, tests and tools need.
# Non-interactive and idempotent; run as root (or through sudo) on a fresh machine.
# --worker: then also the Python reference worker's environment (cluster/install-worker.sh, .venv-worker/); when
# that fails (no access to the package index) this script still succeeds, and the tests that need the
# environment report SKIPPED.
set -euo pipefail

worker=0
for arg in "$@"; do
  case "$arg" in
    --worker) worker=1 ;;
    *) echo "install-deps: unknown argument '$arg' (usage: install-deps.sh [--worker])" >&2; exit 2 ;;
  esac
done

install_worker() {
  [ "$worker" -eq 1 ] || return 0
  if ! bash "$(dirname "$0")/install-worker.sh"; then
    echo "install-deps: the worker environment is not installed; the tests labelled worker that need it are skipped" >&2
  fi
}

packages=(
  # toolchain
  build-essential cmake ninja-build pkg-config git
  # the compiler cache the build uses when present (CMakeLists.txt, SATSPLAT_CCACHE)
  ccache
  # libraries (docs/architecture.md, "Modules and layering", names each module's; src/photogrammetry links
  # OpenCV for the tie points and Ceres for the RPC bias adjustment)
  libeigen3-dev libgdal-dev gdal-bin libproj-dev proj-bin libhdf5-dev hdf5-tools
  libopencv-dev libspdlog-dev libfmt-dev libgtest-dev libgmock-dev libbenchmark-dev
  libceres-dev nlohmann-json3-dev libcli11-dev libtomlplusplus-dev liberfa-dev
  libopenmpi-dev openmpi-bin
  # image output used by quicklooks and tests
  libpng-dev
  # the report's browser test (tests/report/browser_test.cc): headless chromium takes a screenshot of the page
  chromium
  # the Python reference worker's virtual environment (cluster/install-worker.sh)
  python3 python3-venv
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  install_worker
  exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then exec sudo -E bash "$0" "$@"; fi
  echo "install-deps: must run as root to install: ${missing[*]}" >&2
  exit 1
fi

echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
install_worker
