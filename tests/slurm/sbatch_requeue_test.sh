#!/usr/bin/env bash
# cluster/slurm/satsplat-run.sbatch without Slurm: a stub `satsplat` and a stub `scontrol` on PATH. The script
# must pass SIGTERM (Slurm's --signal=B:TERM@120) on to the step, requeue the job when satsplat exits with the
# interrupted status (75), not requeue on success or on an error, add --resume to a requeued job's command, and
# not take a launcher's exit 0 for success when satsplat wrote no status file.
# Usage: sbatch_requeue_test.sh SBATCH_SCRIPT WORK_DIR
set -euo pipefail
script=$1
work=$2
rm -rf "$work"
mkdir -p "$work/bin"
fail() { echo "FAIL: $*" >&2; exit 1; }

# The stub satsplat: records its arguments, then exits with $STUB_EXIT, or on SIGTERM writes "term" and exits 75
# (as satsplat does after its checkpoint) when $STUB_WAIT_FOR_TERM is 1.
cat >"$work/bin/satsplat" <<'STUB'
#!/usr/bin/env bash
echo "$*" >"$STUB_DIR/args"
# Like `satsplat run`, the status file in the --out folder (unless STUB_NO_STATUS=1: the ranks never ran).
out=$(echo "$*" | sed -n 's/.* --out \([^ ]*\).*/\1/p')
[ "${STUB_NO_STATUS:-0}" = 1 ] || echo '{}' >"$out/status.json"
if [ "${STUB_WAIT_FOR_TERM:-0}" = 1 ]; then
  trap 'echo term >"$STUB_DIR/term"; exit 75' TERM
  touch "$STUB_DIR/started"
  for _ in $(seq 600); do sleep 0.1; done
  exit 3
fi
exit "${STUB_EXIT:-0}"
STUB
cat >"$work/bin/scontrol" <<'STUB'
#!/usr/bin/env bash
echo "$*" >>"$STUB_DIR/scontrol"
STUB
chmod +x "$work/bin/satsplat" "$work/bin/scontrol"
echo '{}' >"$work/plan.json"

run_case() {  # NAME EXTRA_ENV... ; runs the script in the background, pid in $pid
  local name=$1
  shift
  export STUB_DIR="$work/$name"
  mkdir -p "$STUB_DIR"
  env PATH="$work/bin:$PATH" SATSPLAT=satsplat SATSPLAT_PLAN="$work/plan.json" SATSPLAT_OUT="$STUB_DIR/out" \
    SATSPLAT_LAUNCHER=none SLURM_JOB_ID=4242 "$@" bash "$script" >"$STUB_DIR/log" 2>&1 &
  pid=$!
}

# 1. SIGTERM to the batch shell: passed on, satsplat exits 75, the job is requeued.
run_case term STUB_WAIT_FOR_TERM=1 SLURM_RESTART_COUNT=0
for _ in $(seq 300); do [ -f "$work/term/started" ] && break; sleep 0.1; done
[ -f "$work/term/started" ] || fail "the stub never started: $(cat "$work/term/log")"
kill -TERM "$pid"
status=0
wait "$pid" || status=$?
[ "$status" = 75 ] || fail "exit status $status after SIGTERM, expected 75: $(cat "$work/term/log")"
[ -f "$work/term/term" ] || fail "SIGTERM was not passed on to the step: $(cat "$work/term/log")"
grep -qx "requeue 4242" "$work/term/scontrol" || fail "no 'scontrol requeue 4242': $(cat "$work/term/log")"
if grep -q -- "--resume" "$work/term/args"; then fail "a first run resumed: $(cat "$work/term/args")"; fi

# 2. Success and an error: no requeue, the status passes through.
run_case ok STUB_EXIT=0
status=0
wait "$pid" || status=$?
[ "$status" = 0 ] || fail "exit status $status on success"
[ ! -f "$work/ok/scontrol" ] || fail "requeued a successful run"
run_case error STUB_EXIT=1
status=0
wait "$pid" || status=$?
[ "$status" = 1 ] || fail "exit status $status on an error, expected 1"
[ ! -f "$work/error/scontrol" ] || fail "requeued a failed run"

# 2b. A launcher that exits 0 without satsplat having run (srun after a failed task launch): an error.
run_case nostatus STUB_EXIT=0 STUB_NO_STATUS=1
status=0
wait "$pid" || status=$?
[ "$status" = 1 ] || fail "exit status $status when satsplat wrote no status file, expected 1: $(cat "$work/nostatus/log")"
grep -q "the ranks did not run" "$work/nostatus/log" || fail "no message for the missing status: $(cat "$work/nostatus/log")"
ls -A "$work/nostatus/out" | grep -q started && fail "the start marker was left in the run folder"

# 3. The requeued job (SLURM_RESTART_COUNT > 0) resumes; SATSPLAT_REQUEUE=0 keeps it out of the queue.
run_case requeued STUB_EXIT=75 SLURM_RESTART_COUNT=1 SATSPLAT_REQUEUE=0
status=0
wait "$pid" || status=$?
[ "$status" = 75 ] || fail "exit status $status, expected 75"
grep -q -- "--resume" "$work/requeued/args" || fail "a requeued job did not resume: $(cat "$work/requeued/args")"
[ ! -f "$work/requeued/scontrol" ] || fail "requeued with SATSPLAT_REQUEUE=0"
echo "PASS"
