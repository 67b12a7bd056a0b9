#!/usr/bin/env bash
# `make demo`: train a model if there is none, run each scene through ROS (pr2_sim + perception_node via
# pick_place_project.launch), wait for output_<n>.yaml, then score everything against the simulator's truth.
# Variables: MODEL= (an existing model), MODELS_DIR= (another model library), CAPTURES= (per object, default 100),
# SCENES= (default "1 2 3"), RESULTS= (default results/), JOBS= (capture processes, default 2),
# SCENE_TIMEOUT= (seconds per scene, default 420), EXECUTE= (1: pick and place after the YAML, default; 0: YAML only),
# LAYOUT= (a seed: that random layout, pr2_perception.sim.layouts, instead of the scenes; its test_scene_num is
# 100 + seed).
# CHALLENGE= (1: also the challenge world, in-process: scripts/run_challenge, default; 0: skip it),
# WORLDS= (your own worlds, space-separated WORLD:PICK_LIST[:DROPBOX] entries, each run and judged under its
# test_scene_num; with WORLDS, SCENES defaults to none).
set -uo pipefail
cd "$(dirname "$0")/.."
source tools/env.sh
RESULTS=$(realpath -m "${RESULTS:-results}")
MODEL=$(realpath -m "${MODEL:-$RESULTS/model.npz}")
CAPTURES=${CAPTURES:-100}
WORLDS=${WORLDS:-}
if [ -n "$WORLDS" ]; then SCENES=${SCENES:-}; else SCENES=${SCENES:-1 2 3}; fi
JOBS=${JOBS:-2}
SCENE_TIMEOUT=${SCENE_TIMEOUT:-420}
EXECUTE=${EXECUTE:-1}   # 1: pr2_mover calls pick_place_routine and the arm really picks and places
MODELS_DIR=${MODELS_DIR:+$(realpath "$MODELS_DIR")}
LAYOUT=${LAYOUT:-}
[ -n "$LAYOUT" ] && SCENES=$((100 + LAYOUT))
mkdir -p "$RESULTS"
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
models_arg=(); [ -n "$MODELS_DIR" ] && models_arg=(--models-dir "$MODELS_DIR")

if [ ! -f "$MODEL" ]; then
  echo "[demo] no model at $MODEL: capturing $CAPTURES samples per object and training"
  python3 scripts/feature_capture.py --in-process --models config/pick_list_3.yaml --captures "$CAPTURES" \
    --jobs "$JOBS" --out "$RESULTS/training_set.npz" "${models_arg[@]}" || exit 1
  python3 scripts/train_svm.py --training-set "$RESULTS/training_set.npz" --out "$MODEL" || exit 1
else
  echo "[demo] using the model $MODEL"
fi

# a private master port, so a user's roscore is left alone
export ROS_PORT=$((20000 + RANDOM % 20000))
export ROS_MASTER_URI="http://127.0.0.1:$ROS_PORT"
status=0
# one run per scene, then per own world (its scene number read from the world file, the files made absolute)
run_scene=() run_world=() run_pick=() run_box=() world_entries=()
for scene in $SCENES; do run_scene+=("$scene"); run_world+=(""); run_pick+=(""); run_box+=(""); done
for entry in $WORLDS; do
  IFS=: read -r w pick box <<<"$entry"
  [ -f "$w" ] && w=$(realpath "$w")
  pick=$(realpath -m "$pick"); box=$(realpath -m "${box:-config/dropbox.yaml}")
  n=$(python3 -c 'import sys; from pr2_perception.sim.world import SceneSpec
try:
    print(SceneSpec.load(sys.argv[1]).test_scene_num or "")
except Exception as exc:
    sys.exit(f"[demo] WORLDS entry {sys.argv[1]!r}: {exc}")' "$w") || exit 2
  [ -n "$n" ] || { echo "[demo] WORLDS: $w has no test_scene_num (it names output_<n>.yaml)"; exit 2; }
  run_scene+=("$n"); run_world+=("$w"); run_pick+=("$pick"); run_box+=("$box"); world_entries+=(--world "$w:$pick:$box")
done
for i in "${!run_scene[@]}"; do
  scene=${run_scene[$i]}
  out="$RESULTS/output_$scene.yaml"
  executed="$RESULTS/execution_$scene.yaml"
  rm -f "$out" "$executed" "$RESULTS/executed_requests_$scene.yaml" "$RESULTS/scene_${scene}_after.png"
  exec_args=()
  [ "$EXECUTE" = 1 ] && exec_args=(execute:=true report_dir:="$RESULTS")
  world_args=(scene:="$scene")
  [ -n "${run_world[$i]}" ] && world_args+=(world:="${run_world[$i]}" pick_list:="${run_pick[$i]}"
                                            dropbox:="${run_box[$i]}")
  [ -n "$LAYOUT" ] && world_args=(layout:="$LAYOUT")
  echo "[demo] scene $scene: roslaunch pr2_perception pick_place_project.launch ${world_args[*]}"
  log="$RESULTS/scene_$scene.log"
  roslaunch --no-summary -p "$ROS_PORT" pr2_perception pick_place_project.launch "${world_args[@]}" \
    model:="$MODEL" output_dir:="$RESULTS" models_dir:="$MODELS_DIR" "${exec_args[@]}" >"$log" 2>&1 &
  launch_pid=$!
  start=$(date +%s)
  done_yet() {  # the YAML is written and, when executing, every item is placed or was tried twice (pr2_mover)
    [ -f "$out" ] || return 1
    [ "$EXECUTE" = 1 ] || return 0
    python3 - "$out" "$RESULTS/executed_requests_$scene.yaml" <<'PY'
import collections, sys, yaml
try:
    wanted = {e["object_name"] for e in (yaml.safe_load(open(sys.argv[1])) or {}).get("object_list") or []}
    sent = (yaml.safe_load(open(sys.argv[2])) or {}).get("requests") or []
except OSError:
    sys.exit(1)
tries = collections.Counter(r["object_name"] for r in sent)
placed = {r["object_name"] for r in sent if r["success"]}
sys.exit(0 if all(n in placed or tries[n] >= 2 for n in wanted) else 1)
PY
  }
  while ! done_yet && kill -0 "$launch_pid" 2>/dev/null && [ $(( $(date +%s) - start )) -lt "$SCENE_TIMEOUT" ]; do
    sleep 1
  done
  sleep 2  # let the last service response reach pr2_mover before the launch goes down
  kill -INT "$launch_pid" 2>/dev/null; wait "$launch_pid" 2>/dev/null
  if [ -f "$out" ]; then
    echo "[demo] scene $scene: $out written after $(( $(date +%s) - start )) s"
  else
    echo "[demo] scene $scene: no $out after $(( $(date +%s) - start )) s; see $log"; tail -n 20 "$log"; status=1
  fi
done

if [ -n "$LAYOUT" ]; then   # evaluate_scenes knows the course's scenes; a layout's outcome is pr2_sim's report
  python3 - "$RESULTS/execution_$SCENES.yaml" <<'PY' || status=1
import sys, yaml
picks = (yaml.safe_load(open(sys.argv[1])) or {}).get("picks") or []
for p in picks:
    print(f"[demo] {p['object_name']:>12} ({p['arm']}): {'placed' if p['success'] else p['message']}")
PY
else
  scenes_arg=(); [ -n "$SCENES" ] && scenes_arg=(--scenes $SCENES)
  python3 scripts/evaluate_scenes --model "$MODEL" --results "$RESULTS" "${scenes_arg[@]}" "${world_entries[@]}" \
    "${models_arg[@]}" || status=1
fi
if [ -z "$LAYOUT" ] && [ "${CHALLENGE:-1}" = 1 ]; then
  echo "[demo] the challenge world: scripts/run_challenge (turn to each side, recognise, merge, output_challenge.yaml)"
  python3 scripts/run_challenge --model "$MODEL" --results "$RESULTS" "${models_arg[@]}" || status=1
fi
echo "[demo] results in $RESULTS: output_<n>.yaml, scene_<n>_clusters.png, confusion matrices, summary.json"
exit $status
