#!/usr/bin/env bash
# The CUDA backend's check on a GPU machine, in one go (docs/benchmarks.md, "Compute backends"):
#   here, once:        bash cluster/gpu_check.sh --prepare   (copies Eigen, GoogleTest and fmt's headers into
#                                                             .gpu-deps/, ignored)
#   on the device:     bash cluster/gpu_check.sh             (carry .gpu-deps; a few minutes on 16 cores)
# Builds cluster/gpu_check/ (src/splat on both backends, the parity probe and src/optim's trainer; needs only CUDA,
# CMake, ninja and a C++ compiler, as the lent machines have), runs the CUDA parity tests of the rasterizer, the
# shading, the image formation, Adam, the losses and densification (and their kernels on the host), the trainer and
# the resident step (every one must pass, none skip), then gpu_bench: the parity probe of compute.backend = cuda, the
# rasterizer benchmark, the trainer's step on the CPU, with device renders and resident on the device in the same
# run, and the resident step at 2 M surfels with its projection to the paper's 12,000 iterations. The card, the driver, the results and the times go to stdout and to
# $OUT/gpu_check.log (when $OUT is set: the device machine's output folder). Not yet run on a device.
set -euo pipefail
cd "$(dirname "$0")/.."
deps=.gpu-deps
if [[ "${1:-}" == "--prepare" ]]; then
  rm -rf "$deps"
  mkdir -p "$deps"
  cp -r /usr/include/eigen3 "$deps/eigen3"
  cp -r /usr/src/googletest "$deps/googletest"
  mkdir -p "$deps/fmt" && cp -r /usr/include/fmt "$deps/fmt/fmt"
  du -sh "$deps"
  exit 0
fi
[[ -f "$deps/eigen3/Eigen/Core" && -f "$deps/googletest/CMakeLists.txt" && -f "$deps/fmt/fmt/format.h" ]] ||
  { echo "gpu_check: no $deps (run bash cluster/gpu_check.sh --prepare here and carry $deps)" >&2; exit 1; }
build=${BUILD_DIR:-/tmp/satsplat-gpu-check}
log=${OUT:-/tmp}/gpu_check.log
exec > >(tee "$log") 2>&1
date -u
git log -1 --format='commit %h %s' 2>/dev/null || true
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv
nvcc --version | tail -2
# sm_90 (H100, H200) unless CUDA_ARCH says otherwise: one architecture halves nvcc's time.
cmake -S cluster/gpu_check -B "$build" -G Ninja -DEIGEN_DIR="$PWD/$deps/eigen3" -DGTEST_DIR="$PWD/$deps/googletest" \
  -DFMT_DIR="$PWD/$deps/fmt" \
  -DCMAKE_CUDA_ARCHITECTURES="${CUDA_ARCH:-90}" > /dev/null
time cmake --build "$build" -j"$(nproc)"
suites="rasterizer_cuda shading_cuda image_formation_cuda image_formation_kernels adam_cuda losses_cuda loss_kernels densify_cuda densify_kernels trainer_cuda resident_step resident_step_cuda"
for suite in $suites; do "$build/${suite}_test" --gtest_brief=0; done |
  tee "$build/tests.txt"
# A skipped test here means the device was not usable: a failure of the check, not a pass.
if grep -q "SKIPPED" "$build/tests.txt"; then
  echo "gpu_check: the CUDA tests skipped: no usable device" >&2
  exit 1
fi
echo "gpu_check: the CUDA parity tests pass"
OMP_NUM_THREADS=2 "$build/gpu_bench" 9
echo "gpu_check: done"
