#!/usr/bin/env bash
# Coverage-guided fuzzing of satsplat's readers of untrusted input with libFuzzer (docs/reliability.md,
# "Fuzzing"): builds every fuzz target with clang, ASan and UBSan in its own build folder, starts each from its
# seeds (written by the target itself) and its regression corpus, runs it for a bounded time in libFuzzer's fork
# mode (a crash, hang or out-of-memory is kept as an artefact and the run goes on), and prints per target the
# executions, the corpus size and the artefacts found.
#
#   tests/fuzz/run_fuzzers.sh [SECONDS_PER_TARGET (default 60)] [TARGET ...]
#   targets: rpc_gdal rpc_json satnerf_json plan job_toml model_hdf5 (default: all)
#   env: SATSPLAT_FUZZ_BUILD (default build-fuzz), SATSPLAT_FUZZ_JOBS (default 2)
#
# Artefacts land in $SATSPLAT_FUZZ_BUILD/artifacts/<target>/; a fixed finding's artefact goes into
# tests/fuzz/regressions/<target>/, which the normal build's ctest pass (label fuzz) replays.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
build=${SATSPLAT_FUZZ_BUILD:-$root/build-fuzz}
jobs=${SATSPLAT_FUZZ_JOBS:-2}
seconds=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(rpc_gdal rpc_json satnerf_json plan job_toml model_hdf5)

# clang with libFuzzer's runtime and OpenMP for clang (Debian 12: clang-14).
packages=(clang libclang-rt-14-dev libomp-14-dev)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" -ne 0 ]; then
    echo "run_fuzzers: needs ${missing[*]} (apt-get install as root)" >&2
    exit 1
  fi
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

launcher=()
command -v ccache >/dev/null 2>&1 && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang \
  -DCMAKE_CXX_COMPILER=clang++ -DSATSPLAT_FUZZ=ON -DSATSPLAT_CUDA=OFF -DSATSPLAT_BUILD_BENCHMARKS=OFF \
  -DSATSPLAT_WERROR=OFF "${launcher[@]}" >/dev/null
cmake --build "$build" --target satsplat_fuzzers -j"$jobs"

bin=$build/tests/fuzz
printf '%-14s %12s %10s %8s %10s\n' target executions exec/s corpus artefacts
for t in "${targets[@]}"; do
  corpus=$build/corpus/$t
  artefacts=$build/artifacts/$t
  mkdir -p "$corpus" "$artefacts"
  "$bin/fuzz_${t}_seeds" --write-seeds "$corpus" >/dev/null
  if [ -d "$root/tests/fuzz/regressions/$t" ]; then cp "$root/tests/fuzz/regressions/$t"/* "$corpus"/ 2>/dev/null || true; fi
  log=$build/fuzz_$t.log
  (cd "$build" && "$bin/fuzz_$t" "$corpus" -fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1 \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=4096 -artifact_prefix="$artefacts/" >"$log" 2>&1) || true
  # Fork mode's status lines: "#<executions>: cov: ... exec/s: <n> oom/timeout/crash: a/b/c time: ..."
  last=$(grep -E '^#[0-9]+:' "$log" | tail -1 || true)
  execs=$(sed -E 's/^#([0-9]+):.*/\1/' <<<"$last")
  rate=$(sed -nE 's/.*exec\/s: ([0-9]+).*/\1/p' <<<"$last")
  printf '%-14s %12s %10s %8s %10s\n' "$t" "${execs:-?}" "${rate:-?}" "$(ls "$corpus" | wc -l)" \
    "$(ls "$artefacts" | wc -l)"
done
echo "logs: $build/fuzz_<target>.log; artefacts: $build/artifacts/<target>/"
