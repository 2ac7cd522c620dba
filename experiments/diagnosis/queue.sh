#!/usr/bin/env bash
# Run diagnosis rungs one after another in the background, from a frozen checkout, into a store
# outside every work tree; each sweep resumes what the store already holds, so rerunning the same
# command after a stop continues where it was.
#
#   experiments/diagnosis/queue.sh CODE_DIR STORE_DIR RUNG.yaml [RUNG.yaml ...]   # start
#   kill -STOP -- -$(cat STORE_DIR/queue-RUNG.pgid)    # pause it (e.g. while timing a test suite)
#   kill -CONT -- -$(cat STORE_DIR/queue-RUNG.pgid)    # resume
#
# CODE_DIR: a clone with its own .venv (`git clone . /tmp/frozen && make -C /tmp/frozen install`),
# so edits to the working checkout do not reach running trainings. STORE_DIR gets mlflow.db, the
# runs' work folders (runs/), one log per rung (RUNG.log) and the queue's process group in
# queue-RUNG.pgid, RUNG its first rung (one file per queue, so two queues can share a store).
# WORKERS (default 2) runs in parallel per rung; THREADS (default: the cores split over WORKERS)
# threads per run, so two queues can share the machine (e.g. WORKERS=1 THREADS=1 each on two
# cores); SWEEP_ARGS more sweep options (e.g. SWEEP_ARGS="--task single_object" to run part of a
# rung first).
set -u
if [ "$#" -lt 3 ]; then
  sed -n 2,17p "$0"
  exit 2
fi
[ -x "$1/.venv/bin/caiman" ] || { echo "error: CODE_DIR $1: no .venv/bin/caiman (make install there)" >&2; exit 2; }
for exp in "${@:3}"; do
  [ -f "$1/$exp" ] || { echo "error: $exp: no such rung in $1" >&2; exit 2; }
done
code=$(cd "$1" && pwd) store=$(mkdir -p "$2" && cd "$2" && pwd)
pgid_file="$store/queue-$(basename "$3" .yaml).pgid"
shift 2
run_all() {
  for exp in "$@"; do
    log="$store/$(basename "$exp" .yaml).log"
    echo "=== $(date -Is) start $exp (code $(git -C "$code" rev-parse --short HEAD))" >> "$log"
    (cd "$code" && MLFLOW_TRACKING_URI="sqlite:///$store/mlflow.db" CAIMAN_WORKDIR="$store/runs" \
      OMP_WAIT_POLICY=PASSIVE .venv/bin/caiman sweep "$exp" --workers "${WORKERS:-2}" ${THREADS:+--threads "$THREADS"} ${SWEEP_ARGS:-} --no-gifs) >> "$log" 2>&1
    echo "=== $(date -Is) end $exp rc=$?" >> "$log"
  done
}
export -f run_all
export code store pgid_file
setsid bash -c 'echo $$ > "$pgid_file"; run_all "$@"' queue "$@" < /dev/null > /dev/null 2>&1 &
sleep 1
echo "queued $# rung(s); logs in $store, process group $(cat "$pgid_file") ($pgid_file)"
