#!/usr/bin/env bash
# The CUDA backend's check on a machine with a GPU, in one go: build the CUDA targets, run the parity tests
# (ctest label `cuda`: every one must pass, none skip), the parity probe that compute.backend = cuda runs, then
# the rasterizer benchmark on the CPU and on the device in the same run (`bench raster --backend`), and print
# what docs/benchmarks.md records (the card, the driver, the tests' results and times, both benchmark tables). Usage: bash cluster/gpu_check.sh [BUILD_DIR] (default build-gpu).
# Results also go to $OUT (when set: the device machine's output folder) as gpu_check.log. Needs the
# project's build dependencies on that machine (cluster/install-deps.sh); not yet run on a device.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-gpu}
log=${OUT:-/tmp}/gpu_check.log
exec > >(tee "$log") 2>&1
date -u
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSATSPLAT_CUDA=ON > /dev/null
cmake --build "$build" -j"$(nproc)" --target splat_rasterizer_cuda_test compute_backend_choice_test satsplat
"$build/tests/splat/splat_rasterizer_cuda_test" --gtest_brief=0
# A skipped test here means the device was not usable: a failure of the check, not a pass.
if "$build/tests/splat/splat_rasterizer_cuda_test" 2>&1 | grep -q "SKIPPED"; then
  echo "gpu_check: the CUDA tests skipped: no usable device" >&2
  exit 1
fi
echo "gpu_check: the CUDA parity tests pass"
"$build/tests/compute/compute_backend_choice_test" --gtest_brief=0
"$build/cluster/satsplat" bench raster --backend cuda --repeats 7 --no-dense
"$build/cluster/satsplat" bench raster --backend cpu --repeats 7 --no-dense
echo "gpu_check: done"
