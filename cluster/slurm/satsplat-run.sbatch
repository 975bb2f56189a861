#!/usr/bin/env bash
# satsplat-run.sbatch: run `satsplat run PLAN --out OUT` across a Slurm allocation, one MPI rank per task.
#
# Submit from the folder that should hold the logs (Slurm does not create the logs/ folder: make it first):
#
#   mkdir -p logs
#   SATSPLAT_PLAN=$PWD/plan.json SATSPLAT_OUT=$PWD/run sbatch --nodes=4 --ntasks-per-node=4 \
#       cluster/slurm/satsplat-run.sbatch
#
# Every `#SBATCH` line below is a default; an option on the sbatch command line overrides it. The SATSPLAT_*
# variables are read from the environment the job inherits (sbatch exports the submitting shell's environment
# by default, `--export=ALL`), or can be set with `sbatch --export=ALL,SATSPLAT_PLAN=...,SATSPLAT_OUT=...`
# (commas separate --export items, so a value with a comma must come from the environment instead).
# See cluster/slurm/README.md and docs/regional-run.md.
#
#SBATCH --job-name=satsplat
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=4
#   One rank per GPU: with --gpus-per-task=1 Slurm gives each task its own GPU; satsplat binds the GPU of its
#   node-local rank modulo the visible device count (device 0 where Slurm narrowed CUDA_VISIBLE_DEVICES).
#   Uncomment on a GPU cluster (keep commented on CPU-only clusters; some sites also need --gres=gpu:N):
##SBATCH --gpus-per-task=1
#SBATCH --cpus-per-task=8
#SBATCH --time=24:00:00
#SBATCH --output=logs/%x-%j.out
#SBATCH --error=logs/%x-%j.err
#   Site-specific options (uncomment and edit as needed):
##SBATCH --partition=gpu
##SBATCH --account=myproject
#   Time limit and preemption: Slurm sends SIGTERM to this script 120 s before the end (B: the batch shell only);
#   the script passes it to the ranks, which checkpoint at their next step and exit 75 (satsplat's "interrupted"
#   status), and the script then requeues the job, which resumes the run (SLURM_RESTART_COUNT > 0: --resume).
#SBATCH --requeue
#SBATCH --signal=B:TERM@120

set -euo pipefail

# ---- variables (override through the environment) ---------------------------------------------------------
SATSPLAT=${SATSPLAT:-satsplat}              # the satsplat binary (a path, or a name found in PATH)
SATSPLAT_PLAN=${SATSPLAT_PLAN:-}            # plan.json written by `satsplat plan` (required)
SATSPLAT_OUT=${SATSPLAT_OUT:-}              # the run folder: status.json, tiles/, mosaic/ (required)
SATSPLAT_CONFIG=${SATSPLAT_CONFIG:-}        # optional job.toml (`--config`)
SATSPLAT_SET=${SATSPLAT_SET:-}              # optional `key=value` items separated by spaces, each becomes `--set`
SATSPLAT_RESUME=${SATSPLAT_RESUME:-0}       # 1: add `--resume` (skip tiles whose outputs are complete and valid);
                                            # a requeued job (SLURM_RESTART_COUNT > 0) always resumes
SATSPLAT_LOG_LEVEL=${SATSPLAT_LOG_LEVEL:-}  # optional `--log-level` (debug, info, warn, error)
SATSPLAT_EXTRA_ARGS=${SATSPLAT_EXTRA_ARGS:-} # any further arguments of `satsplat run`, split on spaces
# How the ranks are launched inside the allocation:
#   srun   (default) `srun --mpi=$SATSPLAT_SRUN_MPI`: Slurm starts the tasks and gives OpenMPI its PMIx wire-up.
#   mpirun  OpenMPI's mpirun reads the allocation itself (use where Slurm has no PMIx plugin).
#   none    run a single process in the batch step (a one-rank run; no MPI launcher at all).
SATSPLAT_LAUNCHER=${SATSPLAT_LAUNCHER:-srun}
# srun's MPI plugin. OpenMPI needs PMIx (or PMI-2 where OpenMPI was built with it): with Debian 12's Slurm
# (MpiDefault=none) and OpenMPI, plain `srun` makes MPI_Init fail ("OMPI was not built with SLURM's PMI
# support") and --mpi=pmi2 fails the same way; --mpi=pmix gives one MPI_COMM_WORLD. Set it empty to use the
# cluster's MpiDefault (check `srun --mpi=list`).
SATSPLAT_SRUN_MPI=${SATSPLAT_SRUN_MPI-pmix}
SATSPLAT_SRUN_ARGS=${SATSPLAT_SRUN_ARGS:-}  # extra srun arguments (e.g. --gpu-bind=closest), split on spaces
SATSPLAT_MPIRUN=${SATSPLAT_MPIRUN:-mpirun}  # the mpirun binary (must be the MPI satsplat was built with)
SATSPLAT_MPIRUN_ARGS=${SATSPLAT_MPIRUN_ARGS:-} # extra mpirun arguments, split on spaces
SATSPLAT_OVERSUBSCRIBE=${SATSPLAT_OVERSUBSCRIBE:-0} # 1: mpirun --oversubscribe (more ranks than cores)
# mpirun's --bind-to. OpenMPI binds each rank to one core by default, which would squeeze a rank's
# OMP_NUM_THREADS threads onto one core; `none` leaves the placement to the allocation's cpuset.
SATSPLAT_MPIRUN_BIND=${SATSPLAT_MPIRUN_BIND:-none}
# Seconds mpirun waits after passing SIGTERM to the ranks before it kills them (OpenMPI's
# odls_base_sigkill_timeout, 1 s by default: too short for a rank to write its checkpoint).
SATSPLAT_MPIRUN_KILL_WAIT=${SATSPLAT_MPIRUN_KILL_WAIT:-60}
# 1 (default): when satsplat exits with the interrupted status, `scontrol requeue` the job; 0: just exit.
SATSPLAT_REQUEUE=${SATSPLAT_REQUEUE:-1}
# satsplat's exit status after SIGTERM / SIGINT with its state saved (satsplat::kExitInterrupted, sysexits'
# EX_TEMPFAIL; `satsplat --help` lists the exit statuses).
SATSPLAT_EXIT_INTERRUPTED=75

die() { echo "satsplat-run.sbatch: $*" >&2; exit 2; }

[ -n "$SATSPLAT_PLAN" ] || die "SATSPLAT_PLAN is not set (the plan.json written by 'satsplat plan')"
[ -n "$SATSPLAT_OUT" ] || die "SATSPLAT_OUT is not set (the run's output folder)"
[ -f "$SATSPLAT_PLAN" ] || die "plan not found: $SATSPLAT_PLAN"
[ -z "$SATSPLAT_CONFIG" ] || [ -f "$SATSPLAT_CONFIG" ] || die "config not found: $SATSPLAT_CONFIG"
command -v "$SATSPLAT" >/dev/null 2>&1 || die "satsplat binary not found: $SATSPLAT (set SATSPLAT)"
SATSPLAT=$(command -v "$SATSPLAT")

# One OpenMP thread per CPU of the task (1 where --cpus-per-task was not given).
export OMP_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}

mkdir -p "$SATSPLAT_OUT"

# ---- the satsplat command --------------------------------------------------------------------------------
cmd=("$SATSPLAT")
[ -z "$SATSPLAT_LOG_LEVEL" ] || cmd+=(--log-level "$SATSPLAT_LOG_LEVEL")
cmd+=(run "$SATSPLAT_PLAN" --out "$SATSPLAT_OUT")
[ -z "$SATSPLAT_CONFIG" ] || cmd+=(--config "$SATSPLAT_CONFIG")
words() { read -r -a _words <<<"$1" || true; }  # split on blanks, no globbing
words "$SATSPLAT_SET"; for kv in "${_words[@]}"; do cmd+=(--set "$kv"); done
# A job that Slurm requeued (preemption, node failure, `scontrol requeue`) continues the run it started.
if [ "$SATSPLAT_RESUME" = 1 ] || [ "${SLURM_RESTART_COUNT:-0}" -gt 0 ]; then cmd+=(--resume); fi
words "$SATSPLAT_EXTRA_ARGS"; cmd+=("${_words[@]}")

# ---- the launcher ----------------------------------------------------------------------------------------
ntasks=${SLURM_NTASKS:-1}
case "$SATSPLAT_LAUNCHER" in
  srun)
    launch=(srun)
    [ -z "$SATSPLAT_SRUN_MPI" ] || launch+=(--mpi="$SATSPLAT_SRUN_MPI")
    # Since Slurm 22.05 srun no longer inherits --cpus-per-task from sbatch: pass it on explicitly.
    [ -z "${SLURM_CPUS_PER_TASK:-}" ] || launch+=(--cpus-per-task="$SLURM_CPUS_PER_TASK")
    words "$SATSPLAT_SRUN_ARGS"; launch+=("${_words[@]}")
    ;;
  mpirun)
    # OpenMPI's mpirun takes the hosts and slots of the allocation from Slurm; -np makes the count explicit.
    launch=("$SATSPLAT_MPIRUN" -np "$ntasks")
    [ "$(id -u)" -ne 0 ] || launch+=(--allow-run-as-root)
    [ "$SATSPLAT_OVERSUBSCRIBE" != 1 ] || launch+=(--oversubscribe)
    [ -z "$SATSPLAT_MPIRUN_BIND" ] || launch+=(--bind-to "$SATSPLAT_MPIRUN_BIND")
    launch+=(--mca odls_base_sigkill_timeout "$SATSPLAT_MPIRUN_KILL_WAIT")
    launch+=(-x OMP_NUM_THREADS)
    words "$SATSPLAT_MPIRUN_ARGS"; launch+=("${_words[@]}")
    ;;
  none)
    launch=()
    ;;
  *)
    die "SATSPLAT_LAUNCHER must be srun, mpirun or none (got '$SATSPLAT_LAUNCHER')"
    ;;
esac

echo "satsplat-run.sbatch: job ${SLURM_JOB_ID:-?} (${SLURM_JOB_NAME:-?}) on ${SLURM_JOB_NUM_NODES:-1} node(s)" \
     "[${SLURM_JOB_NODELIST:-$(hostname -s)}], $ntasks task(s), ${SLURM_CPUS_PER_TASK:-1} CPU(s) per task," \
     "GPUs per task: ${SLURM_GPUS_PER_TASK:-none}"
echo "satsplat-run.sbatch: started $(date -u +%Y-%m-%dT%H:%M:%SZ); OMP_NUM_THREADS=$OMP_NUM_THREADS"
echo "satsplat-run.sbatch: ${launch[*]:+${launch[*]} }${cmd[*]}"

# The step runs in the background so that this shell can take Slurm's SIGTERM (--signal=B:TERM@...) or a SIGINT
# and pass it on. srun must not get it: srun takes SIGTERM as "cancel the step" and its tasks are killed at once
# (seen on Slurm 22.05), so under srun the signal goes to the job's steps themselves (`scancel --signal`, which
# leaves the batch step, this shell, alone); mpirun passes it to its ranks; `none` is satsplat itself.
child=
forward() {
  echo "satsplat-run.sbatch: $1 at $(date -u +%Y-%m-%dT%H:%M:%SZ); passing it to the step" >&2
  [ -n "$child" ] || return 0
  if [ "$SATSPLAT_LAUNCHER" = srun ] && [ -n "${SLURM_JOB_ID:-}" ]; then
    scancel --signal="$1" "$SLURM_JOB_ID" 2>/dev/null || kill -"$1" "$child" 2>/dev/null || true
  else
    kill -"$1" "$child" 2>/dev/null || true
  fi
}
trap 'forward TERM' TERM
trap 'forward INT' INT
# A marker of this start: a run that exits 0 has written its status.json after it (see below).
started_marker=$SATSPLAT_OUT/.satsplat-run.sbatch.${SLURM_JOB_ID:-$$}.started
touch "$started_marker"
"${launch[@]}" "${cmd[@]}" &
child=$!
status=0
wait "$child" || status=$?
# A trapped signal ends `wait` early (status 128 + signal): wait on until the step itself has exited.
while kill -0 "$child" 2>/dev/null; do
  status=0
  wait "$child" || status=$?
done
trap - TERM INT
# srun can exit 0 when its tasks failed to launch (seen on Slurm 22.05: "task 0 launch failed: Unspecified
# error", exit 0): success counts only when satsplat wrote its status file during this step.
if [ "$status" -eq 0 ] && { [ ! -f "$SATSPLAT_OUT/status.json" ] || [ "$started_marker" -nt "$SATSPLAT_OUT/status.json" ]; }; then
  echo "satsplat-run.sbatch: the launcher exited 0 but satsplat wrote no $SATSPLAT_OUT/status.json:" \
       "the ranks did not run (see the launcher's messages above)" >&2
  status=1
fi
rm -f "$started_marker"

echo "satsplat-run.sbatch: finished $(date -u +%Y-%m-%dT%H:%M:%SZ) with exit status $status" \
     "(status file: $SATSPLAT_OUT/status.json)"
if [ "$status" -eq "$SATSPLAT_EXIT_INTERRUPTED" ] && [ "$SATSPLAT_REQUEUE" = 1 ] && [ -n "${SLURM_JOB_ID:-}" ]; then
  # Interrupted with its checkpoints written: back into the queue; the requeued job resumes the run.
  echo "satsplat-run.sbatch: interrupted; requeueing job $SLURM_JOB_ID (scontrol requeue)"
  scontrol requeue "$SLURM_JOB_ID" || echo "satsplat-run.sbatch: scontrol requeue $SLURM_JOB_ID failed" >&2
fi
exit "$status"
