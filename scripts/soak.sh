#!/usr/bin/env bash
# Soak test of the trainer's fault handling (a script, not a test: about 35 minutes here).
#
# Phase 1, kills: PettingZoo multiwalker through env workers for SOAK_ITERATIONS iterations
# (about 30 minutes here), with an env worker killed (SIGKILL) every SOAK_WORKER_KILL_S
# seconds and the trainer itself killed with SIGKILL three times, each time resumed with
# `train --resume`. Checks that the run completes with one metrics row per iteration
# (iterations lost: 0) and counts the episodes the worker kills discarded.
#
# Phase 2, determinism: the same scenario for SOAK_CHECK_ITERATIONS iterations, once
# uninterrupted and once killed with SIGKILL three times and resumed (no worker kills, so the
# simulator is deterministic): every column of metrics.csv but the wall-clock ones must be equal.
#
# Phase 3, SUMO: scenarios/sumo-intersection.toml for SOAK_SUMO_ITERATIONS iterations with a
# SUMO env worker killed every SOAK_WORKER_KILL_S seconds, the trainer killed with SIGKILL three
# times and resumed, and a second `train --resume` of the same directory started while the
# first trains, which must be refused naming it (one writer per run directory). Checks one row
# per iteration, none twice.
#
# SOAK_PHASES picks the phases (default "1 2 3").
#
# Settings: multiwalker as shipped but 4 envs x 500 steps an iteration with every iteration
# starting new episodes (the scenario carries them across iterations, and a resume cannot
# carry a simulator's state, so phase 2 could not be bit for bit), 4 evaluation episodes every
# 5th iteration, 2 workers, and up to 100 restarts per worker (the default 10 is too few for a
# kill a minute).
# Needs `scripts/setup-python.sh` and a release build of the trainer and the env worker
# (`cargo build --release --workspace`).
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${MACRPO:-target/release/macrpo}"
out="${SOAK_OUT:-runs/soak-$(date +%Y%m%d-%H%M%S)}"
iterations="${SOAK_ITERATIONS:-700}"
check_iterations="${SOAK_CHECK_ITERATIONS:-40}"
sumo_iterations="${SOAK_SUMO_ITERATIONS:-150}"
phases=" ${SOAK_PHASES:-1 2 3} "
worker_kill_s="${SOAK_WORKER_KILL_S:-60}"
[[ -x "$bin" ]] || { echo "soak: $bin not found; run scripts/setup-python.sh && cargo build --release --workspace first" >&2; exit 1; }
mkdir -p "$out"
size=(--set run.envs=4 --set run.steps_per_iteration=500 --set run.carry_episodes=false
      --set run.eval_episodes=4 --set run.eval_every=5
      --set env.pettingzoo.workers=2 --set env.pettingzoo.max_restarts=100)
log="$out/soak.log"
say() { echo "soak: $*" | tee -a "$log" >&2; }

rows() { [[ -f "$1/metrics.csv" ]] && echo $(( $(wc -l < "$1/metrics.csv") - 1 )) || echo 0; }

# Starts (or resumes) a training run of $scenario in the background; sets $pid.
scenario=scenarios/multiwalker.toml
start() {
  local dir="$1" n="$2"
  if [[ -f "$dir/scenario.toml" ]]; then
    "$bin" train --resume "$dir" >>"$dir.stdout" 2>>"$dir.stderr" &
  else
    "$bin" train "$scenario" --out "$dir" --set run.iterations="$n" "${size[@]}" \
      >>"$dir.stdout" 2>>"$dir.stderr" &
  fi
  pid=$!
  started_at=$(date +%s)
}

# Kills the trainer $pid with SIGKILL once it has written a row past $2 (run directory $1), at a
# random moment of the next 3 seconds (an iteration here: its rollout, update, checkpoint or
# rows), and reaps it. Returns 1 when the trainer ended by itself first; its exit status is
# then in $ended.
ended=0
kill_trainer_after_row() {
  local dir="$1" after="$2"
  while kill -0 "$pid" 2>/dev/null && (( $(rows "$dir") <= after )); do sleep 0.2; done
  sleep "$(( RANDOM % 3 )).$(( RANDOM % 10 ))$(( RANDOM % 10 ))"
  if kill -9 "$pid" 2>/dev/null; then
    wait "$pid" 2>/dev/null || true
    return 0
  fi
  ended=0
  wait "$pid" || ended=$?
  return 1
}

# ---- the kill loop of phases 1 and 3 ---------------------------------------------------------
# Trains $dir to $iterations with worker kills every $worker_kill_s s and three trainer kills;
# with $concurrent set, also starts a second resume of $dir once, while the trainer runs, and
# counts it in $refused when it is refused naming the trainer. Sets $worker_kills,
# $trainer_kills and $secs.
refused=0
kill_loop() {
t0=$(date +%s)
worker_kills=0 trainer_kills=0
start "$dir" "$iterations"
last_worker_kill=$t0
next_trainer_kill=$(( iterations / 4 ))
tried_concurrent=0
while true; do
  if ! kill -0 "$pid" 2>/dev/null; then
    if wait "$pid"; then break; fi
    say "the trainer exited with an error; see $dir.stderr"; exit 1
  fi
  if [[ -n "${concurrent:-}" ]] && (( tried_concurrent == 0 && $(rows "$dir") >= 2 )); then
    tried_concurrent=1
    before=$(rows "$dir")
    if "$bin" train --resume "$dir" >"$dir.concurrent" 2>&1; then
      say "a second resume of $dir ran beside the first"; exit 1
    fi
    if grep -q "is in use: process $pid " "$dir.concurrent"; then refused=1; fi
    say "second resume beside the trainer (pid $pid): $(head -c 300 "$dir.concurrent")"
    (( $(rows "$dir") >= before )) || { say "rows went missing"; exit 1; }
  fi
  now=$(date +%s)
  # Not while the trainer starts its workers: a worker killed while it makes its first env is
  # a start-up failure (reported, the run resumable), not the fault under test.
  if (( now - last_worker_kill >= worker_kill_s && now - started_at >= 15 )); then
    victim=$(pgrep -P "$pid" -f macrpo-env-worker | shuf -n 1 || true)
    if [[ -n "$victim" ]] && kill -9 "$victim" 2>/dev/null; then
      worker_kills=$(( worker_kills + 1 ))
    fi
    last_worker_kill=$now
  fi
  if (( trainer_kills < 3 && $(rows "$dir") >= next_trainer_kill )); then
    if kill_trainer_after_row "$dir" "$next_trainer_kill"; then
      trainer_kills=$(( trainer_kills + 1 ))
      say "trainer killed (SIGKILL) during iteration $(( $(rows "$dir") + 1 )); resuming"
      next_trainer_kill=$(( next_trainer_kill + iterations / 4 ))
      start "$dir" "$iterations"
    elif (( ended == 0 )); then
      break
    else
      say "the trainer exited with $ended; see $dir.stderr"; exit 1
    fi
  fi
  sleep 1
done
secs=$(( $(date +%s) - t0 ))
}

# ---- phase 1: worker kills every minute, three trainer kills ---------------------------------
if [[ "$phases" == *" 1 "* ]]; then
dir="$out/kills"
say "phase 1: $iterations iterations in $dir, a worker killed every ${worker_kill_s}s, the trainer killed 3 times"
kill_loop
python3 - "$dir" "$iterations" "$worker_kills" "$trainer_kills" "$secs" <<'PY' | tee -a "$log"
import csv, pathlib, sys
d, n, wk, tk, secs = pathlib.Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
rows = list(csv.DictReader(open(d / "metrics.csv")))
its = [int(float(r["iteration"])) for r in rows]
discarded = sum(int(float(r["discarded_episodes"])) for r in rows)
restarts = (d.parent / (d.name + ".stderr")).read_text().count("restarting it")
damaged = len(list(d.rglob("*.damaged")))
ok = its == list(range(1, n + 1)) and wk > 0 and restarts > 0
print(f"phase 1: {n} iterations in {secs / 60:.1f} min; worker kills {wk} (restarts logged {restarts}); "
      f"trainer SIGKILLs survived {tk}; episodes discarded {discarded}; "
      f"iterations lost {n - len(set(its))}; rows duplicated {len(its) - len(set(its))}; damaged files {damaged}")
sys.exit(0 if ok and tk == 3 else 1)
PY

fi

# ---- phase 2: an uninterrupted run and a killed one agree --------------------------------------
if [[ "$phases" == *" 2 "* ]]; then
say "phase 2: $check_iterations iterations, uninterrupted and killed 3 times"
ref="$out/uninterrupted" cut="$out/killed"
start "$ref" "$check_iterations"
wait "$pid" || { say "the uninterrupted run failed; see $ref.stderr"; exit 1; }
start "$cut" "$check_iterations"
kills=0
for after in $(( check_iterations / 4 )) $(( check_iterations / 2 )) $(( 3 * check_iterations / 4 )); do
  if kill_trainer_after_row "$cut" "$after"; then kills=$(( kills + 1 )); say "killed after row $(rows "$cut")"; fi
  start "$cut" "$check_iterations"
done
wait "$pid" || { say "the resumed run failed; see $cut.stderr"; exit 1; }
python3 - "$ref" "$cut" "$kills" <<'PY' | tee -a "$log"
import csv, sys
def table(d):
    rows = list(csv.DictReader(open(f"{d}/metrics.csv")))
    evals = list(csv.DictReader(open(f"{d}/eval_metrics.csv")))
    return [{k: v for k, v in r.items() if not k.endswith("_s")} for r in rows] + evals
a, b, kills = table(sys.argv[1]), table(sys.argv[2]), int(sys.argv[3])
same = a == b
print(f"phase 2: {len(b)} metrics and evaluation rows after {kills} SIGKILLs and resumes; metrics equal to the uninterrupted run: {same}")
sys.exit(0 if same and kills == 3 else 1)
PY
fi

# ---- phase 3: SUMO, worker and trainer kills and a second writer -----------------------------
if [[ "$phases" == *" 3 "* ]]; then
scenario=scenarios/sumo-intersection.toml
size=(--set env.sumo.max_restarts=100)
iterations=$sumo_iterations
dir="$out/sumo"
concurrent=1
say "phase 3: SUMO, $iterations iterations in $dir, a worker killed every ${worker_kill_s}s, the trainer killed 3 times, a second resume beside it"
kill_loop
python3 - "$dir" "$iterations" "$worker_kills" "$trainer_kills" "$secs" "$refused" <<'PY' | tee -a "$log"
import csv, pathlib, sys
d, n, wk, tk, secs, refused = pathlib.Path(sys.argv[1]), *map(int, sys.argv[2:])
its = [int(float(r["iteration"])) for r in csv.DictReader(open(d / "metrics.csv"))]
evals = [(r["iteration"], r["name"]) for r in csv.DictReader(open(d / "eval_metrics.csv"))]
discarded = sum(int(float(r["discarded_episodes"])) for r in csv.DictReader(open(d / "metrics.csv")))
restarts = (d.parent / (d.name + ".stderr")).read_text().count("restarting it")
damaged = len(list(d.rglob("*.damaged")))
ok = its == list(range(1, n + 1)) and len(evals) == len(set(evals)) and wk > 0 and restarts > 0 and refused == 1
print(f"phase 3 (SUMO): {n} iterations in {secs / 60:.1f} min; worker kills {wk} (restarts logged {restarts}); "
      f"trainer SIGKILLs survived {tk}; second writer refused: {bool(refused)}; episodes discarded {discarded}; "
      f"iterations lost {n - len(set(its))}; rows duplicated {len(its) - len(set(its))} "
      f"(evaluation rows {len(evals) - len(set(evals))}); damaged files {damaged}")
sys.exit(0 if ok and tk == 3 else 1)
PY
fi
say "done; logs in $out"
