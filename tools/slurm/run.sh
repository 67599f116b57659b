#!/usr/bin/env bash
# A single-node Slurm on this host running a small asfm sweep as a job array, checked against
# the same sweep run by asfm itself (docs/SWEEPS.md, "Slurm, verified").
#
#   bash tools/slurm/run.sh OUT [SWEEP_FILE]      (just slurm-sweep OUT)
#
# 1. installs Debian's slurm-wlm and munge if missing (apt-get; needs root);
# 2. writes OUT/slurm/slurm.conf for one node, localhost, 2 CPUs (select/cons_tres, no cgroups:
#    proctrack/linuxproc, task/none; no accounting), state and spool under OUT/slurm;
# 3. starts munged, slurmctld -D and slurmd -D in the background (no systemd needed) and
#    records their pids in OUT/slurm/*.pid;
# 4. `asfm sweep --file SWEEP_FILE --out OUT/cluster --emit-jobs OUT/jobs.txt`, then
#    `sbatch --wait --array=0-(N-1)` of a script that runs line SLURM_ARRAY_TASK_ID+1;
# 5. `asfm sweep --collect OUT/cluster`, the same sweep locally into OUT/local, and a diff of
#    the two summaries without the timing and status columns (exit 1 if they differ);
# 6. stops the daemons it started (by their recorded pids).
#
# Environment: ASFM (the binary; default ${CARGO_TARGET_DIR:-target}/release/asfm, built by
# the recipe), SLURM_KEEP=1 leaves the daemons running. Not run in CI (docs/SWEEPS.md).
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ $# -lt 1 ]; then
  echo "usage: $0 OUT [SWEEP_FILE]" >&2
  exit 2
fi
mkdir -p "$1"
out=$(cd "$1" && pwd)
sweep=${2:-tools/slurm/tiny.toml}
asfm=${ASFM:-${CARGO_TARGET_DIR:-$(pwd)/target}/release/asfm}
asfm=$(readlink -f "$asfm")
[ -x "$asfm" ] || { echo "no asfm binary at $asfm (cargo build --release -p asfm)" >&2; exit 1; }

say() { printf '\n== %s\n' "$*"; }

say "packages: slurm-wlm, munge"
if ! command -v slurmctld >/dev/null 2>&1 || ! command -v munged >/dev/null 2>&1; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    slurm-wlm munge >/dev/null
fi
slurmctld -V

state="$out/slurm"
rm -rf "$state"
mkdir -p "$state/state" "$state/spool"
conf="$state/slurm.conf"
export SLURM_CONF="$conf"
cat >"$conf" <<EOF
# One node, this host. Written by tools/slurm/run.sh.
ClusterName=asfm
SlurmctldHost=localhost(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SwitchType=switch/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
StateSaveLocation=$state/state
SlurmdSpoolDir=$state/spool
SlurmctldPidFile=$state/slurmctld.pid
SlurmdPidFile=$state/slurmd.pid
SlurmctldLogFile=$state/slurmctld.log
SlurmdLogFile=$state/slurmd.log
SlurmctldPort=6817
SlurmdPort=6818
NodeName=localhost NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=asfm Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
echo "wrote $conf"

pids=()
stop() {
  if [ "${SLURM_KEEP:-0}" = 1 ]; then
    echo "daemons left running: ${pids[*]:-none} (SLURM_CONF=$conf)"
    return
  fi
  for pid in "${pids[@]:-}"; do
    [ -n "$pid" ] && kill "$pid" 2>/dev/null || true
  done
  # Reap them, so that none is left as a zombie of this shell.
  for pid in "${pids[@]:-}"; do
    [ -n "$pid" ] && wait "$pid" 2>/dev/null || true
  done
}
trap stop EXIT

say "munged"
mkdir -p /run/munge /var/log/munge /var/lib/munge /etc/munge
if [ ! -s /etc/munge/munge.key ]; then
  if command -v mungekey >/dev/null 2>&1; then
    mungekey --create --keyfile=/etc/munge/munge.key
  else
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
  fi
fi
chmod 0400 /etc/munge/munge.key
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  # Root runs it here (--force: root-owned key and socket), in the foreground of a
  # background job so that its pid is ours to stop.
  munged --force --foreground --socket=/run/munge/munge.socket.2 \
    --pid-file="$state/munged.pid" >"$state/munged.log" 2>&1 &
  pids+=($!)
  for _ in $(seq 50); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
fi
munge -n | unmunge | grep -E 'STATUS|UID'

say "slurmctld -D, slurmd -D"
slurmctld -D -f "$conf" >"$state/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D -N localhost -f "$conf" >"$state/slurmd.out" 2>&1 &
pids+=($!)
for _ in $(seq 100); do
  if sinfo -h -N -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then break; fi
  sleep 0.2
done
sinfo -N -l || { tail -20 "$state"/slurmctld.log "$state"/slurmd.log; exit 1; }
scontrol show node localhost | sed -n '1,6p'

say "asfm sweep --emit-jobs"
jobs="$out/jobs.txt"
rm -rf "$out/cluster" "$out/local"
"$asfm" sweep --file "$sweep" --out "$out/cluster" --emit-jobs "$jobs"
n=$(wc -l <"$jobs")
sed -n 1p "$jobs"

say "sbatch --wait --array=0-$((n - 1))"
cat >"$out/array.sbatch" <<EOF
#!/bin/bash
#SBATCH --job-name=asfm-sweep
#SBATCH --cpus-per-task=1
#SBATCH --output=$out/slurm-%A_%a.out
export RAYON_NUM_THREADS=\$SLURM_CPUS_PER_TASK RUST_LOG=error
echo "task \$SLURM_ARRAY_TASK_ID on \$(hostname): line \$((SLURM_ARRAY_TASK_ID + 1)) of $jobs"
sed -n "\$((SLURM_ARRAY_TASK_ID + 1))p" "$jobs" | sh
EOF
start=$(date +%s)
sbatch --parsable --wait --array=0-$((n - 1)) "$out/array.sbatch" >"$out/sbatch.txt" &
sbatch_pid=$!
sleep 2
squeue -l || true
wait "$sbatch_pid"
job=$(cut -d';' -f1 "$out/sbatch.txt")
echo "job array $job finished in $(( $(date +%s) - start )) s"
scontrol show job "$job" 2>/dev/null | grep -E 'JobId|JobState|ExitCode|ArrayTaskId' || true
for f in "$out"/slurm-"$job"_*.out; do echo "--- $(basename "$f")"; cat "$f"; done

say "asfm sweep --collect"
"$asfm" sweep --collect "$out/cluster"

say "the same sweep run by asfm itself (--jobs 2)"
"$asfm" sweep --file "$sweep" --out "$out/local" --jobs 2

say "diff of the summaries (without status, wall_s, run_time_s, timing_s.*)"
stable() {
  awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) keep[i] = ($i != "status" && $i != "wall_s" && $i != "run_time_s" && $i !~ /^timing_s\./) }
           { line = ""; for (i = 1; i <= NF; i++) if (keep[i]) line = line (line == "" ? "" : ",") $i; print line }' "$1"
}
stable "$out/cluster/summary.csv" >"$out/cluster.stable.csv"
stable "$out/local/summary.csv" >"$out/local.stable.csv"
if diff "$out/cluster.stable.csv" "$out/local.stable.csv"; then
  echo "identical: $(($(wc -l <"$out/cluster.stable.csv") - 1)) runs, $(head -1 "$out/cluster.stable.csv" | tr ',' '\n' | wc -l) columns"
else
  echo "the Slurm sweep and the local sweep differ" >&2
  exit 1
fi
