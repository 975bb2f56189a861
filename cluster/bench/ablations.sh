#!/usr/bin/env bash
# The paper's ablation table of the geometric stage (SatSplatDiff, "Ablation study"): the optimise stage with every
# cue, without the shadows, without the multi-scale refinement, without densification and without the depth
# prior, on one scene from one initial DSM, then the table of their exported DSMs against the truth (MAE_reg of the
# whole tile, buildings, beside buildings and open ground with their biases, and completeness; metrics.json).
# Each run is a tile job in OUT/<name>: rerunning the script resumes the unfinished ones from their checkpoints
# and skips the finished ones, so a schedule longer than a session spreads over several.
# Usage: cluster/bench/ablations.sh SCENE INIT_DSM OUT [ITERATIONS] [-- --set key=value ...]
#   ITERATIONS: optimise.iterations (default 12000, the paper's; densification stops at half of it, not before
#   its start at 500)
#   SATSPLAT: the executable (default build/cluster/satsplat); ONLY: names to run (e.g. "all no_shadows")
# The refine stage and the training-view renders are off: the table is the geometric stage's.
set -euo pipefail
[[ $# -ge 3 ]] || { sed -n '2,12p' "$0" >&2; exit 2; }
scene=$(realpath "$1"); init=$(realpath "$2"); out=$3; shift 3
iterations=12000
if [[ $# -gt 0 && $1 != "--" ]]; then iterations=$1; shift; fi
[[ $# -gt 0 && $1 == "--" ]] && shift
exe=$(realpath "${SATSPLAT:-build/cluster/satsplat}")
mkdir -p "$out"
declare -A ablation=(
  [all]=""
  [no_shadows]="--set optimise.shadows=false"
  [no_multiscale]="--set optimise.multiscale=false"
  [no_densify]="--set optimise.densify=false"
  [no_depth_prior]="--set optimise.depth_prior=false"
)
names=(all no_shadows no_multiscale no_densify no_depth_prior)
for name in ${ONLY:-${names[@]}}; do
  [[ -n "${ablation[$name]+x}" ]] || { echo "ablations: no ablation '$name' (${names[*]})" >&2; exit 2; }
  if [[ -f "$out/$name/metrics.json" ]]; then echo "ablations: $name done"; continue; fi
  echo "ablations: $name ($(date -u +%H:%M:%S) UTC)"
  # shellcheck disable=SC2086
  "$exe" reconstruct "$scene" --out "$out/$name" --init-dsm "$init" \
    --set optimise.iterations="$iterations" --set optimise.densification.stop=$((iterations / 2 > 500 ? iterations / 2 : 500)) \
    --set export.renders=false --set refine.enabled=false ${ablation[$name]} "$@" > "$out/$name.log" 2>&1
done
python3 - "$out" "${names[@]}" <<'PY'
import json, os, sys
out, names = sys.argv[1], sys.argv[2:]
print("| run | MAE_reg | buildings | beside buildings | open ground | completeness |")
print("|---|---|---|---|---|---|")
for n in names:
    p = os.path.join(out, n, "metrics.json")
    if not os.path.exists(p):
        print(f"| {n} | (not finished) | | | | |")
        continue
    e = json.load(open(p))["dsm_eval"]["exported"]
    f = lambda x: f"{x['mae_reg_m']:.3f} ({x['bias_m']:+.2f})"
    print(f"| {n} | {e['mae_reg_m']:.3f} | {f(e['buildings'])} | {f(e['near_buildings'])} | {f(e['open_ground'])} "
          f"| {e['completeness']:.3f} |")
PY
