#!/usr/bin/env bash
# Throughput of `satsplat run` on this machine: tiles per hour at -np 1 and -np 2 over a 9-tile plan of the
# tiny scene, and the coordinator's overhead per tile, from the run's status.json:
#   overhead per tile = mean over tiles of (finished_s - started_s) - seconds
# (what the coordinator sees a tile take beyond the tile job itself: messages, the poll interval, status writes);
#   idle = (elapsed_s x ranks - sum of seconds) / tiles also counts the ranks waiting at the end of the queue.
# Usage: cluster/bench/tiles_per_hour.sh [BUILD_DIR] [ITERATIONS] [SCRATCH]
set -euo pipefail
build=${1:-build}
iterations=${2:-100}
scratch=${3:-$(mktemp -d)}
exe=$(realpath "$build/cluster/satsplat")
mpi=(mpirun --oversubscribe)
[ "$(id -u)" -eq 0 ] && mpi+=(--allow-run-as-root)
cd "$scratch"
[ -d tiny ] || "$exe" synth --preset tiny --seed 1 --out tiny > /dev/null
"$exe" plan tiny --out plan.json --dsm tiny/init/SYN_001_DSM_init.tif --tile-size 24 --overlap 4 > /dev/null
sets=(--set "initialise.dsm=$PWD/tiny/init/SYN_001_DSM_init.tif" --set "optimise.iterations=$iterations"
      --set refine.enabled=false --set export.renders=false --no-mosaic)
for cfg in "1 1" "1 2" "2 1"; do
  read -r np threads <<< "$cfg"
  out=run_np${np}_omp${threads}
  rm -rf "$out"
  start=$(date +%s.%N)
  OMP_NUM_THREADS=$threads "${mpi[@]}" -x OMP_NUM_THREADS -np "$np" "$exe" run plan.json --out "$out" "${sets[@]}" \
      > "$out.log" 2>&1
  end=$(date +%s.%N)
  python3 - "$out/status.json" "$np" "$threads" "$start" "$end" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); np_, threads = int(sys.argv[2]), int(sys.argv[3])
wall = float(sys.argv[5]) - float(sys.argv[4])
tiles = [t for t in s["tiles"] if t["state"] == "done"]
busy = sum(t["seconds"] for t in tiles)
overhead = sum(t["finished_s"] - t["started_s"] - t["seconds"] for t in tiles) / len(tiles)
idle = (s["elapsed_s"] * np_ - busy) / len(tiles)
print(f"np {np_} OMP {threads}: {len(tiles)} tiles, command {wall:.1f} s, queue {s['elapsed_s']:.1f} s, "
      f"{3600 * len(tiles) / s['elapsed_s']:.0f} tiles/h, mean tile {busy / len(tiles):.2f} s, "
      f"coordinator overhead {overhead * 1000:.1f} ms/tile, rank idle {idle * 1000:.0f} ms/tile")
PY
done
