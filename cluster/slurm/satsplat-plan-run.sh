#!/usr/bin/env bash
# satsplat-plan-run.sh: plan a dataset (on this host) and submit satsplat-run.sbatch for the plan.
#
#   satsplat-plan-run.sh DATASET OUT [sbatch options...]
#
# 1. Writes the plan with `satsplat plan DATASET --out PLAN $SATSPLAT_PLAN_ARGS`, unless PLAN exists already
#    (a resumed run must bring the same plan; set SATSPLAT_REPLAN=1 to plan again for a new OUT).
# 2. Makes the logs folder and submits cluster/slurm/satsplat-run.sbatch with SATSPLAT_PLAN and SATSPLAT_OUT
#    set; the other SATSPLAT_* variables of the template (SATSPLAT, SATSPLAT_CONFIG, SATSPLAT_SET,
#    SATSPLAT_RESUME, SATSPLAT_LAUNCHER, ...) pass through from this environment. The sbatch options given
#    here come after the template's defaults and the logs paths, so they override them.
# Prints the job id on stdout (sbatch --parsable), or sbatch's own output when --wait is among the options.
#
# Environment:
#   SATSPLAT             satsplat binary (default: satsplat in PATH)
#   SATSPLAT_PLAN        the plan file (default: OUT.plan.json, next to OUT)
#   SATSPLAT_PLAN_ARGS   options of `satsplat plan`, split on blanks, e.g. "--tile-size 256 --overlap 32"
#   SATSPLAT_REPLAN      1: plan again even if SATSPLAT_PLAN exists
#   SATSPLAT_LOGS        folder of the job logs (default: ./logs)
#
# Example: 4 GPU nodes, 4 ranks (one per GPU) per node:
#   SATSPLAT_PLAN_ARGS="--tile-size 256 --overlap 32" SATSPLAT_CONFIG=job.toml \
#     cluster/slurm/satsplat-plan-run.sh /data/JAX_214 /scratch/jax214 \
#     --nodes=4 --ntasks-per-node=4 --gpus-per-task=1 --cpus-per-task=8 --time=12:00:00
set -euo pipefail

die() { echo "satsplat-plan-run: $*" >&2; exit 2; }
[ $# -ge 2 ] || die "usage: $0 DATASET OUT [sbatch options...]"
DATASET=$1
OUT=$2
shift 2

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
TEMPLATE=$HERE/satsplat-run.sbatch
[ -f "$TEMPLATE" ] || die "template not found: $TEMPLATE"
SATSPLAT=${SATSPLAT:-satsplat}
command -v "$SATSPLAT" >/dev/null 2>&1 || die "satsplat binary not found: $SATSPLAT (set SATSPLAT)"
SATSPLAT=$(command -v "$SATSPLAT")
command -v sbatch >/dev/null 2>&1 || die "sbatch not found (run this on a Slurm submission host)"
[ -e "$DATASET" ] || die "dataset not found: $DATASET"

# Absolute paths: the job may start in another folder than this one.
abs() { case "$1" in /*) echo "$1" ;; *) echo "$PWD/$1" ;; esac; }
OUT=$(abs "${OUT%/}")
PLAN=$(abs "${SATSPLAT_PLAN:-$OUT.plan.json}")
LOGS=$(abs "${SATSPLAT_LOGS:-logs}")

if [ ! -f "$PLAN" ] || [ "${SATSPLAT_REPLAN:-0}" = 1 ]; then
  read -r -a plan_args <<<"${SATSPLAT_PLAN_ARGS:-}" || true
  mkdir -p "$(dirname "$PLAN")"
  echo "satsplat-plan-run: $SATSPLAT plan $DATASET --out $PLAN ${plan_args[*]}" >&2
  "$SATSPLAT" plan "$DATASET" --out "$PLAN" "${plan_args[@]}"
else
  echo "satsplat-plan-run: using the existing plan $PLAN (SATSPLAT_REPLAN=1 to plan again)" >&2
fi

mkdir -p "$LOGS" "$OUT"
export SATSPLAT SATSPLAT_PLAN="$PLAN" SATSPLAT_OUT="$OUT"
exec sbatch --parsable --output="$LOGS/%x-%j.out" --error="$LOGS/%x-%j.err" "$@" "$TEMPLATE"
