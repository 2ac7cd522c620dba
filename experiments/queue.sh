#!/usr/bin/env bash
# Run sweeps one after another in the background, from a frozen checkout, into a store outside every
# work tree; each sweep resumes what the store already holds, so rerunning the same command after a
# stop continues where it was.
#
#   experiments/queue.sh CODE_DIR STORE_DIR STEP [STEP ...]   # start
#   kill -STOP -- -$(cat STORE_DIR/queue-NAME.pgid)           # pause it (e.g. while timing tests)
#   kill -CONT -- -$(cat STORE_DIR/queue-NAME.pgid)           # resume
#
# STEP: an experiment YAML (relative to CODE_DIR), optionally with its own sweep options in the same
# argument, e.g. "experiments/paper-cart.yaml --method caiman --seed 0"; steps run in the order given.
# CODE_DIR: a clone with its own .venv (`git clone . /tmp/frozen && make -C /tmp/frozen install`),
# so edits to the working checkout do not reach running trainings. STORE_DIR gets mlflow.db, the
# runs' work folders (runs/), the queue's log in queue-NAME.log (every step's sweep output) and its
# process group in queue-NAME.pgid, NAME the first step's experiment, or NAME-2, NAME-3, ... while a
# queue of that name is alive (files per queue, so two queues can share a store, even with steps of
# the same experiment, without interleaving their logs; a dead queue's name is taken again, its log
# appended to).
# WORKERS (default 2) runs in parallel per step; THREADS (default: the cores split over
# WORKERS) threads per run, so two queues can share the machine (e.g. WORKERS=1 THREADS=1 each on two
# cores); SWEEP_ARGS sweep options for every step; WAIT=1 runs the steps in the foreground
# (no process group file).
set -u
if [ "$#" -lt 3 ]; then
  awk 'NR > 1 && !/^#/ { exit } NR > 1' "$0"  # the header above
  exit 2
fi
for step in "${@:3}"; do
  read -r exp _ <<< "$step"
  [ -f "$1/$exp" ] || { echo "error: step '$step': no experiment YAML $exp in $1" >&2; exit 2; }
done
[ -x "$1/.venv/bin/caiman" ] || { echo "error: CODE_DIR $1: no .venv/bin/caiman (make install there)" >&2; exit 2; }
code=$(cd "$1" && pwd) store=$(mkdir -p "$2" && cd "$2" && pwd)
read -r first _ <<< "$3"
base="$store/queue-$(basename "$first" .yaml)" n=1
pgid_file="$base.pgid"
while [ -s "$pgid_file" ] && kill -0 -- "-$(cat "$pgid_file")" 2>/dev/null; do
  n=$((n + 1)) pgid_file="$base-$n.pgid"
done
log="${pgid_file%.pgid}.log"
shift 2
run_all() {
  for step in "$@"; do
    read -r exp args <<< "$step"
    echo "=== $(date -Is) start $step (code $(git -C "$code" rev-parse --short HEAD))" >> "$log"
    # shellcheck disable=SC2086  # the step's and SWEEP_ARGS' options are word-split on purpose
    (cd "$code" && MLFLOW_TRACKING_URI="sqlite:///$store/mlflow.db" CAIMAN_WORKDIR="$store/runs" \
      OMP_WAIT_POLICY=PASSIVE .venv/bin/caiman sweep "$exp" --workers "${WORKERS:-2}" ${THREADS:+--threads "$THREADS"} \
      $args ${SWEEP_ARGS:-} --no-gifs) >> "$log" 2>&1
    rc=$?  # before $(date) below resets it
    echo "=== $(date -Is) end $step rc=$rc" >> "$log"
  done
}
export -f run_all
export code store pgid_file log
if [ "${WAIT:-0}" = 1 ]; then
  run_all "$@"
  exit 0
fi
setsid bash -c 'echo $$ > "$pgid_file"; run_all "$@"' queue "$@" < /dev/null > /dev/null 2>&1 &
sleep 1
echo "queued $# step(s); log $log, process group $(cat "$pgid_file") ($pgid_file)"
