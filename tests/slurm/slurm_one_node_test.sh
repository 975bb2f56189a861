#!/usr/bin/env bash
# A real one-node Slurm cluster on this machine runs cluster/slurm/satsplat-run.sbatch on a tiny plan.
#
#   slurm_one_node_test.sh SATSPLAT_BINARY SCRATCH_DIR
#
# Installs Debian's slurm-wlm and munge (and jq, to read status.json) with apt-get when they are missing, starts
# munged, slurmctld and slurmd as root with every file of theirs under SCRATCH_DIR (their own munge socket and
# key, slurm.conf passed through SLURM_CONF, ports off the default ones; /etc is left alone), synthesises the
# tiny scene, runs `satsplat plan`, submits the sbatch template with two tasks (srun --mpi=pmix, the template's
# default), checks the job's state, status.json and the mosaic, then resubmits with SATSPLAT_LAUNCHER=mpirun and
# --resume (every tile must be skipped, the mosaic rebuilt), then a third job that gets SIGTERM mid-optimisation
# and must be requeued by the template and resume every tile where it stopped. The daemons it started are always stopped (trap
# EXIT). Runs as root with no stdin; a second run on the same machine works (SCRATCH_DIR is recreated).
#
# Environment (all optional):
#   SATSPLAT_SLURM_PORT           first of the two ports tried for slurmctld/slurmd (default 16817)
#   SATSPLAT_SLURM_JOB_TIMEOUT    seconds one job may take before the test gives up (default 420)
#   SATSPLAT_SLURM_SKIP_RESUME=1  skip the second (mpirun --resume) job
#   SATSPLAT_SLURM_SKIP_REQUEUE=1 skip the third job (SIGTERM to the batch shell, requeue, resume)
#   SATSPLAT_SLURM_KEEP=1         keep the cluster up at the end (prints how to stop it) - for debugging only
# Exit status: 0 pass, 1 fail, 77 skipped (not root, or no apt-get to install the packages).
set -euo pipefail

SKIP=77
log() { echo "slurm-test: $*"; }
fail() { echo "slurm-test: FAIL: $*" >&2; exit 1; }

[ $# -eq 2 ] || { echo "usage: $0 SATSPLAT_BINARY SCRATCH_DIR" >&2; exit 2; }
SATSPLAT=$(readlink -f "$1")
SCR=$2
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
REPO=$(cd "$HERE/../.." && pwd)
TEMPLATE=$REPO/cluster/slurm/satsplat-run.sbatch
JOB_TIMEOUT=${SATSPLAT_SLURM_JOB_TIMEOUT:-420}
T0=$SECONDS

[ -x "$SATSPLAT" ] || fail "satsplat binary not found or not executable: $1"
[ -f "$TEMPLATE" ] || fail "sbatch template not found: $TEMPLATE"
exec </dev/null

if [ "$(id -u)" -ne 0 ]; then
  log "SKIP: must run as root (slurmd and slurmctld run as root here)"
  exit $SKIP
fi

# ---- packages ----------------------------------------------------------------------------------------------
installed() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"; }
missing=()
for p in slurm-wlm munge jq; do installed "$p" || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  command -v apt-get >/dev/null 2>&1 || { log "SKIP: missing ${missing[*]} and no apt-get"; exit $SKIP; }
  log "installing ${missing[*]} (apt-get, non-interactive)"
  # Keep the packages' maintainer scripts from starting system-wide daemons: this test starts its own.
  policy=/usr/sbin/policy-rc.d
  own_policy=0
  if [ ! -e "$policy" ]; then
    printf '#!/bin/sh\nexit 101\n' >"$policy" && chmod 755 "$policy" && own_policy=1
  fi
  export DEBIAN_FRONTEND=noninteractive
  rc=0
  { apt-get update -qq && apt-get install -y -qq --no-install-recommends \
      -o Dpkg::Options::=--force-confdef -o Dpkg::Options::=--force-confold "${missing[@]}"; } || rc=$?
  [ $own_policy -eq 0 ] || rm -f "$policy"
  [ $rc -eq 0 ] || fail "apt-get install ${missing[*]} failed (exit $rc)"
fi
for b in munged munge slurmctld slurmd sbatch sinfo squeue scontrol scancel srun jq gdalinfo mpirun; do
  command -v "$b" >/dev/null 2>&1 || fail "'$b' not found after installing the packages"
done
version() { dpkg-query -W -f='${Version}' "$1"; }
log "packages ready (slurm-wlm $(version slurm-wlm), munge $(version munge)) after $((SECONDS - T0)) s"

# ---- daemons: start, find, stop --------------------------------------------------------------------------------
MUNGE_DIR=$SCR/munge
SLURM_DIR=$SCR/slurm
PIDFILES=("$SLURM_DIR/slurmd.pid" "$SLURM_DIR/slurmctld.pid" "$MUNGE_DIR/munged.pid")   # stop order

# A pid is alive when it exists and is not a zombie.
alive() { local st; st=$(awk '{print $3}' "/proc/$1/stat" 2>/dev/null) || return 1; [ -n "$st" ] && [ "$st" != Z ]; }

# Stops the daemon named by a pid file of ours, if that pid still runs that daemon (never anything else).
stop_pidfile() {
  local f=$1 name pid comm
  [ -f "$f" ] || return 0
  name=$(basename "$f" .pid)
  pid=$(tr -dc 0-9 <"$f")
  if [ -n "$pid" ] && alive "$pid"; then
    comm=$(cat "/proc/$pid/comm" 2>/dev/null || true)
    if [ "$comm" = "$name" ]; then
      kill -TERM "$pid" 2>/dev/null || true
      for _ in $(seq 50); do alive "$pid" || break; sleep 0.2; done
      if alive "$pid"; then
        log "$name (pid $pid) ignored SIGTERM for 10 s: SIGKILL"
        kill -KILL "$pid" 2>/dev/null || true
      fi
    fi
  fi
  rm -f "$f"
}

dump_logs() {
  local f
  for f in "$SLURM_DIR/log/slurmctld.log" "$SLURM_DIR/log/slurmd.log" "$MUNGE_DIR/munged.log" \
           "$SCR"/logs/*; do
    [ -f "$f" ] || continue
    echo "----- $f (last 150 lines) -----" >&2
    tail -n 150 "$f" >&2 || true
  done
  if [ -f "$SCR/run/status.json" ]; then
    echo "----- $SCR/run/status.json -----" >&2
    cat "$SCR/run/status.json" >&2 || true
  fi
}

# Cancels every job of this test's private cluster (the one of SLURM_CONF=$1, when its slurmctld runs) and
# waits until none is pending or running, so that no slurmstepd or job task outlives slurmd.
cancel_jobs() {
  local conf=$1 ids
  [ -f "$conf" ] && [ -f "$SLURM_DIR/slurmctld.pid" ] || return 0
  alive "$(tr -dc 0-9 <"$SLURM_DIR/slurmctld.pid")" || return 0
  ids=$(SLURM_CONF=$conf squeue -h -o %i 2>/dev/null) || return 0
  [ -n "$ids" ] || return 0
  log "cancelling jobs $(echo "$ids" | tr '\n' ' ')"
  # shellcheck disable=SC2086
  SLURM_CONF=$conf scancel $ids 2>/dev/null || true
  for _ in $(seq 60); do
    [ -z "$(SLURM_CONF=$conf squeue -h -o %i 2>/dev/null)" ] && return 0
    sleep 0.5
  done
  log "jobs still listed 30 s after scancel: $(SLURM_CONF=$conf squeue -h -o '%i %T' 2>/dev/null | tr '\n' ' ')"
}

cleanup() {
  local rc=$?
  trap - EXIT
  set +e
  if [ "$rc" -ne 0 ] && [ "$rc" -ne $SKIP ]; then dump_logs; fi
  if [ "${SATSPLAT_SLURM_KEEP:-0}" = 1 ] && [ "$rc" -eq 0 ]; then
    log "SATSPLAT_SLURM_KEEP=1: cluster left up; stop it with: kill \$(cat ${PIDFILES[*]})"
    exit "$rc"
  fi
  cancel_jobs "$SLURM_DIR/slurm.conf"   # a job sbatch --wait gave up on
  for f in "${PIDFILES[@]}"; do stop_pidfile "$f"; done
  log "daemons stopped; $([ "$rc" -eq 0 ] && echo PASS || echo "exit $rc") after $((SECONDS - T0)) s"
  exit "$rc"
}

# Daemons (and jobs) a previous run left behind, killed before its trap ran, are stopped by their pid files.
cancel_jobs "$SLURM_DIR/slurm.conf"
for f in "${PIDFILES[@]}"; do stop_pidfile "$f"; done
rm -rf "$SCR"
mkdir -p "$SCR"
SCR=$(readlink -f "$SCR")
MUNGE_DIR=$SCR/munge
SLURM_DIR=$SCR/slurm
PIDFILES=("$SLURM_DIR/slurmd.pid" "$SLURM_DIR/slurmctld.pid" "$MUNGE_DIR/munged.pid")
mkdir -p "$MUNGE_DIR" "$SLURM_DIR"/{state,spool,log,tmp} "$SCR/logs"
chmod 755 "$SCR" "$MUNGE_DIR"
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

wait_pidfile() {  # FILE NAME LOG
  for _ in $(seq 100); do
    [ -s "$1" ] && alive "$(tr -dc 0-9 <"$1")" && return 0
    sleep 0.1
  done
  fail "$2 did not start (no live pid in $1 after 10 s; see $3)"
}

# munge: our own key, socket, pid and log files. munged runs as root here (all of Slurm does, too).
dd if=/dev/urandom of="$MUNGE_DIR/munge.key" bs=1024 count=1 status=none
chmod 400 "$MUNGE_DIR/munge.key"
SOCKET=$MUNGE_DIR/munge.socket
munged --socket="$SOCKET" --key-file="$MUNGE_DIR/munge.key" --pid-file="$MUNGE_DIR/munged.pid" \
       --log-file="$MUNGE_DIR/munged.log" --seed-file="$MUNGE_DIR/munged.seed" \
  || fail "munged failed to start (see $MUNGE_DIR/munged.log)"
wait_pidfile "$MUNGE_DIR/munged.pid" munged "$MUNGE_DIR/munged.log"
munge -n -S "$SOCKET" | unmunge -S "$SOCKET" >/dev/null || fail "munge/unmunge round trip failed"

# slurm.conf, after the recipe in shared/design/slurm-one-node.md, with our socket and ports.
port_free() { ! command -v ss >/dev/null 2>&1 || [ -z "$(ss -Hltn "sport = :$1" 2>/dev/null)" ]; }
PORT=${SATSPLAT_SLURM_PORT:-16817}
for _ in $(seq 20); do
  port_free "$PORT" && port_free $((PORT + 1)) && break
  PORT=$((PORT + 2))
done
HOST=$(hostname -s)
CPUS=$(nproc)
MEM_MB=$(awk '/^MemTotal:/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)
export SLURM_CONF=$SLURM_DIR/slurm.conf
# A requeued job waits out its credentials' lifetime before it may start again (AuthInfo cred_expire, 120 s by
# default): short here, so that the requeue job restarts within seconds.
CRED_EXPIRE_S=10
cat >"$SLURM_CONF" <<EOF
ClusterName=satsplattest
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$SOCKET,cred_expire=$CRED_EXPIRE_S
CredType=cred/munge
StateSaveLocation=$SLURM_DIR/state
SlurmdSpoolDir=$SLURM_DIR/spool
SlurmctldPidFile=$SLURM_DIR/slurmctld.pid
SlurmdPidFile=$SLURM_DIR/slurmd.pid
SlurmctldLogFile=$SLURM_DIR/log/slurmctld.log
SlurmdLogFile=$SLURM_DIR/log/slurmd.log
# The job steps' temporary folders (the PMIx plugin's spmix_appdir_<uid>_<job>.<step>) under the test's folder:
# in /tmp they outlive a killed test, and as every fresh cluster counts jobs from 1, a later job of the same
# number fails to launch ("Cannot create directory ... File exists").
TmpFS=$SLURM_DIR/tmp
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
# Keep finished jobs' records at least 5 s (slurmctld purges once a minute): sbatch --wait then polls every 2 s
# (its poll interval grows, up to 32 s, only while it is below MinJobAge / 2).
MinJobAge=5
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM_MB State=UNKNOWN
PartitionName=main Nodes=$HOST Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES
EOF

slurmctld || fail "slurmctld failed to start (see $SLURM_DIR/log/slurmctld.log)"
wait_pidfile "$SLURM_DIR/slurmctld.pid" slurmctld "$SLURM_DIR/log/slurmctld.log"
slurmd || fail "slurmd failed to start (see $SLURM_DIR/log/slurmd.log)"
wait_pidfile "$SLURM_DIR/slurmd.pid" slurmd "$SLURM_DIR/log/slurmd.log"

state=
for _ in $(seq 120); do
  state=$(sinfo -h -n "$HOST" -o %T 2>/dev/null | head -1 || true)
  [ "$state" = idle ] && break
  sleep 0.5
done
[ "$state" = idle ] || { sinfo -N -l >&2 || true; fail "node $HOST not idle after 60 s (state '${state:-none}')"; }
log "one-node cluster up: node $HOST idle, $CPUS CPUs, ports $PORT/$((PORT + 1)), after $((SECONDS - T0)) s"

# ---- the tiny scene and its plan --------------------------------------------------------------------------------
DATA=$SCR/data
DSM=$DATA/init/SYN_001_DSM_init.tif
PLAN=$SCR/plan.json
OUT=$SCR/run
"$SATSPLAT" synth --preset tiny --seed 1 --out "$DATA" >"$SCR/logs/synth.log" 2>&1 \
  || { cat "$SCR/logs/synth.log" >&2; fail "satsplat synth failed"; }
[ -f "$DSM" ] || fail "satsplat synth wrote no $DSM"
"$SATSPLAT" plan "$DATA" --out "$PLAN" --dsm "$DSM" --tile-size 32 --overlap 8 >"$SCR/logs/plan.log" 2>&1 \
  || { cat "$SCR/logs/plan.log" >&2; fail "satsplat plan failed"; }
NTILES=$(jq '.tiles | length' "$PLAN") || fail "plan.json is not JSON with a tiles list"
[ "$NTILES" -ge 2 ] || fail "the plan has $NTILES tiles, expected at least 2"
log "plan: $NTILES tiles, after $((SECONDS - T0)) s"

# ---- submit the template ------------------------------------------------------------------------------------------
# Runs the template as a two-task job with the given extra environment; sets JOB (the job id).
submit() {  # NAME VAR=VALUE...
  local name=$1 out rc=0 t=$SECONDS
  shift
  out=$(env SATSPLAT="$SATSPLAT" SATSPLAT_PLAN="$PLAN" SATSPLAT_OUT="$OUT" \
        SATSPLAT_SET="initialise.dsm=$DSM optimise.iterations=5 refine.enabled=false export.renders=false" "$@" \
        timeout -k 10 "$JOB_TIMEOUT" sbatch --parsable --wait --job-name="$name" --chdir="$SCR" \
          --nodes=1 --ntasks=2 --ntasks-per-node=2 --cpus-per-task=1 --time=15:00 \
          --output="$SCR/logs/%x-%j.out" --error="$SCR/logs/%x-%j.err" "$TEMPLATE") || rc=$?
  JOB=$(echo "$out" | head -1 | cut -d';' -f1)
  if [ "$rc" -eq 124 ] || [ "$rc" -eq 137 ]; then fail "job $name ($JOB) did not finish within $JOB_TIMEOUT s"; fi
  [ -n "$JOB" ] || fail "sbatch did not submit job $name (exit $rc): $out"
  local info jstate jexit
  info=$(scontrol show job "$JOB" 2>/dev/null || true)
  jstate=$(echo "$info" | grep -o 'JobState=[A-Z_]*' | cut -d= -f2)
  jexit=$(echo "$info" | grep -o ' ExitCode=[0-9:]*' | cut -d= -f2)
  log "job $name ($JOB): sbatch --wait exit $rc, JobState=${jstate:-?}, ExitCode=${jexit:-?}, $((SECONDS - t)) s"
  [ "$rc" -eq 0 ] || fail "job $name ($JOB) exited with status $rc"
  [ -z "$jstate" ] || [ "$jstate" = COMPLETED ] || fail "job $name ($JOB) ended in state $jstate"
}

# Every tile done (with `resumed`: every tile reused, none redone), the run on 2 ranks, the mosaic there and
# readable as a COG with the size of the DSM the tiles came from.
check_run() {  # NAME [resumed]
  local status=$OUT/status.json n ndone notdone ranks nreused
  [ -f "$status" ] || fail "$1: no $status"
  n=$(jq '.tiles | length' "$status") || fail "$1: status.json is not JSON with a tiles list"
  ndone=$(jq '[.tiles[] | select(.state == "done")] | length' "$status")
  notdone=$(jq -r '[.tiles[] | select(.state != "done") | "\(.id // .tile // "?"):\(.state)"] | join(" ")' "$status")
  [ "$n" -eq "$NTILES" ] || fail "$1: status.json lists $n tiles, the plan $NTILES"
  [ "$ndone" -eq "$n" ] || fail "$1: $ndone of $n tiles done; not done: $notdone"
  # The ranks shared one MPI_COMM_WORLD of the job's two tasks (singletons would each say 1).
  ranks=$(jq '.ranks' "$status")
  [ "$ranks" = 2 ] || fail "$1: status.json says the run had ${ranks} rank(s), the job 2 tasks (singleton MPI ranks?)"
  if [ "${2:-}" = resumed ]; then
    nreused=$(jq '[.tiles[] | select(.reused == true)] | length' "$status")
    [ "$nreused" -eq "$n" ] || fail "$1: --resume over a finished run redid $((n - nreused)) of $n tiles"
  fi
  local dsm=$OUT/mosaic/dsm.tif want got f size
  for f in "$dsm" "$OUT/mosaic/gaussians.h5" "$OUT/mosaic/gaussians.ply"; do
    [ -s "$f" ] || fail "$1: no $f"
  done
  if ! gdalinfo "$dsm" >"$SCR/logs/gdalinfo-$1.txt" 2>&1; then
    cat "$SCR/logs/gdalinfo-$1.txt" >&2
    fail "$1: gdalinfo cannot read $dsm"
  fi
  want=$(gdalinfo -json "$DSM" | jq -c '.size')
  got=$(gdalinfo -json "$dsm" | jq -c '.size')
  [ "$got" = "$want" ] || fail "$1: mosaic size $got, expected $want (the size of $DSM)"
  size=$got
  want=$(gdalinfo -json "$DSM" | jq -c '.geoTransform')
  got=$(gdalinfo -json "$dsm" | jq -c '.geoTransform')
  [ "$got" = "$want" ] || fail "$1: mosaic geotransform $got, expected $want (that of $DSM)"
  grep -q 'LAYOUT=COG' "$SCR/logs/gdalinfo-$1.txt" || fail "$1: $dsm is not a Cloud-Optimized GeoTIFF (no LAYOUT=COG)"
  log "$1: $n/$n tiles done on $ranks ranks (tiles run by ranks" \
      "$(jq -c '[.tiles[].rank | select(. != null)] | unique' "$status" 2>/dev/null || echo '?')), mosaic $size COG"
}

submit satsplat-srun
check_run srun
jobs_run="srun job $JOB"

if [ "${SATSPLAT_SLURM_SKIP_RESUME:-0}" != 1 ]; then
  # The mpirun launcher, as root with --oversubscribe, and --resume over a finished run: nothing to redo.
  submit satsplat-mpirun-resume SATSPLAT_LAUNCHER=mpirun SATSPLAT_OVERSUBSCRIBE=1 SATSPLAT_RESUME=1
  check_run mpirun-resume resumed
  jobs_run+=", mpirun --resume job $JOB"
fi

if [ "${SATSPLAT_SLURM_SKIP_REQUEUE:-0}" != 1 ]; then
  # Time limit / preemption: SIGTERM to the batch shell (as --signal=B:TERM does) while the tiles optimise. The
  # ranks checkpoint at their next step and exit 75, the template requeues the job, and the requeued job resumes
  # every interrupted tile at the iteration it was interrupted at (not at the last checkpoint interval).
  OUT_RQ=$SCR/run-requeue
  RQ_SET="initialise.dsm=$DSM optimise.iterations=300 job.checkpoint_every=100 refine.enabled=false"
  RQ_SET+=" export.renders=false"
  t=$SECONDS
  JOB=$(env SATSPLAT="$SATSPLAT" SATSPLAT_PLAN="$PLAN" SATSPLAT_OUT="$OUT_RQ" SATSPLAT_SET="$RQ_SET" \
        sbatch --parsable --job-name=satsplat-requeue --chdir="$SCR" --nodes=1 --ntasks=2 --ntasks-per-node=2 \
          --cpus-per-task=1 --time=15:00 --open-mode=append --output="$SCR/logs/%x-%j.out" \
          --error="$SCR/logs/%x-%j.err" "$TEMPLATE" | cut -d';' -f1) || fail "sbatch of the requeue job failed"
  ckpt=
  for i in $(seq $((JOB_TIMEOUT * 5))); do
    ckpt=$(ls "$OUT_RQ"/tiles/*/optimise/checkpoint.h5 2>/dev/null | head -1 || true)
    [ -n "$ckpt" ] && break
    # A job that ended before any checkpoint (its step failed to launch, say) fails the test now, with its log.
    if [ $((i % 10)) -eq 0 ] && [ -z "$(squeue -h -j "$JOB" -o %i 2>/dev/null || true)" ]; then
      cat "$SCR"/logs/satsplat-requeue-"$JOB".out "$SCR"/logs/satsplat-requeue-"$JOB".err >&2 2>/dev/null || true
      fail "requeue job $JOB ended before any tile wrote a checkpoint (its log above)"
    fi
    sleep 0.2
  done
  [ -n "$ckpt" ] || fail "requeue job $JOB: no tile wrote a checkpoint within $JOB_TIMEOUT s"
  scancel --signal=TERM --batch "$JOB" || fail "scancel --signal=TERM --batch $JOB failed"
  log "requeue job $JOB: SIGTERM to its batch shell once $ckpt appeared, after $((SECONDS - t)) s"
  info=
  for _ in $(seq $((JOB_TIMEOUT * 2))); do
    info=$(scontrol show job "$JOB" 2>/dev/null || true)
    echo "$info" | grep -q 'JobState=COMPLETED' && echo "$info" | grep -q 'Restarts=[1-9]' && break
    echo "$info" | grep -qE 'JobState=(FAILED|CANCELLED|TIMEOUT|NODE_FAIL|OUT_OF_MEMORY)' && break
    sleep 0.5
  done
  echo "$info" | grep -q 'Restarts=[1-9]' || fail "requeue job $JOB was not requeued: $(echo "$info" | grep -o 'JobState=[A-Z_]*\|Restarts=[0-9]*' | tr '\n' ' ')"
  echo "$info" | grep -q 'JobState=COMPLETED' || fail "requeue job $JOB did not complete after its requeue: $(echo "$info" | grep -o 'JobState=[A-Z_]*' )"
  OUT=$OUT_RQ check_run requeue
  rq_log=$(cat "$SCR"/logs/satsplat-requeue-"$JOB".out "$SCR"/logs/satsplat-requeue-"$JOB".err 2>/dev/null)
  stopped=$(grep -oE 'optimise: SIG[A-Z]+ at iteration [0-9]+' <<<"$rq_log" | grep -oE '[0-9]+$' | sort -n | tr '\n' ' ')
  resumed=$(grep -oE 'optimise: resuming at iteration [0-9]+' <<<"$rq_log" | grep -oE '[0-9]+$' | sort -n | tr '\n' ' ')
  [ -n "$stopped" ] || fail "requeue job $JOB: no rank logged a checkpoint on SIGTERM"
  [ "$stopped" = "$resumed" ] || fail "requeue job $JOB: tiles stopped at iterations [$stopped] but resumed at [$resumed]"
  grep -q 'requeueing job' <<<"$rq_log" || fail "requeue job $JOB: the template did not requeue it"
  log "requeue job $JOB: stopped at iterations [$stopped], requeued, resumed at the same iterations, done after" \
      "$((SECONDS - t)) s"
  jobs_run+=", SIGTERM + requeue job $JOB"
fi

log "PASS: $jobs_run; logs under $SCR/logs"
