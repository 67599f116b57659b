#!/usr/bin/env bash
# `just peers` without just: build asfm-peers (release), export the data and time asfm, make
# the venv if it is missing, run the peers and print the table.
#   PEERS_THREADS  threads for both sides (RAYON_NUM_THREADS, OPENBLAS_NUM_THREADS,
#                  OMP_NUM_THREADS; default 1: the fairest and steadiest on a shared machine)
#   PEERS_RUNS     timed runs per measurement (default 5)
#   PEERS_CLOCK    wall (default) or cpu: time both sides by process CPU time, steadier on a
#                  loaded shared machine (with PEERS_THREADS=1 it equals wall time when idle)
#   extra arguments go to run.py (e.g. --no-scipy-fd, --only rigid)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$root"
threads="${PEERS_THREADS:-1}"
runs="${PEERS_RUNS:-5}"
export RAYON_NUM_THREADS="$threads" OPENBLAS_NUM_THREADS="$threads" OMP_NUM_THREADS="$threads"
export PEERS_CLOCK="${PEERS_CLOCK:-wall}"
cargo build --release -p asfm-peers
target="${CARGO_TARGET_DIR:-$root/target}"
"$target/release/asfm-peers" --out tools/peers/data --runs "$runs"
if [ ! -x tools/peers/.venv/bin/python ]; then
    bash tools/peers/setup.sh
fi
tools/peers/.venv/bin/python tools/peers/run.py --data tools/peers/data --runs "$runs" "$@" \
    | tee tools/peers/data/table.md
