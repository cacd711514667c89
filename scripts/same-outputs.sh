#!/usr/bin/env bash
# Behaviour check for refactors: runs the same small jobs with two tempdata binaries and compares
# every output byte for byte (metrics.jsonl without its wall-clock column). Covers maze2d,
# AntMaze and pixel-Kitchen collection, state training of every agent and pixel training of two (checkpoints
# with optimiser moments and rollout buffers), evaluation with videos and a heatmap.
#
#   bash scripts/same-outputs.sh OLD_BINARY NEW_BINARY [WORK_DIR]
#
# With KEEP_OLD=1 and a WORK_DIR that already holds an `old` side, the old binary is not run
# again (checking a series of changes against one baseline).
# Run from the repository root (AntMaze collection reads assets/ant_expert.safetensors). About
# 3 minutes per binary on one core.
set -euo pipefail
old=$1 new=$2 work=${3:-$(mktemp -d /tmp/tempdata-same-outputs.XXXXXX)}

jobs() {
  local T=$1 O=$2
  $T --threads 1 collect --env pointmaze-umaze --steps 20000 --seed 0 --out $O/umaze.hdf5 -q
  $T --threads 1 collect --env antmaze-umaze --kind diverse --trajectories 2 --seed 0 --out $O/ant.hdf5 -q
  $T --threads 1 collect --env visual-kitchen-mixed --demos 2 --seed 0 --out $O/vk.hdf5 -q
  $T --threads 1 train --env pointmaze-umaze --dataset $O/umaze.hdf5 --agent tempdata --preset quick --seed 1 \
    --set tempdata.repr_steps=300 --set tempdata.model_steps=100 --set steps=800 --set eval_interval=400 \
    --set eval_episodes=3 --out $O/td -q
  $T --threads 1 eval --run $O/td --episodes 4 --seed 7 --video $O/td/videos --video-episodes 1
  for agent in hiql hilp gcbc; do
    $T --threads 1 train --env pointmaze-umaze --dataset $O/umaze.hdf5 --agent $agent --preset quick --seed 1 \
      --set steps=300 --set eval_interval=300 --set eval_episodes=2 --out $O/$agent -q
  done
  $T --threads 1 train --env pointmaze-umaze --dataset $O/umaze.hdf5 --agent mopo --preset quick --seed 1 \
    --set mopo.model_steps=100 --set mopo.rollout_starts=200 --set mopo.rollout_every=50 --set steps=300 \
    --set eval_interval=300 --set eval_episodes=2 --out $O/mopo -q
  $T --threads 1 train --env antmaze-umaze-diverse --dataset $O/ant.hdf5 --agent gciql --preset quick --seed 1 \
    --set steps=200 --set eval_interval=200 --set eval_episodes=1 --out $O/ant-iql -q
  $T --threads 1 train --env visual-kitchen-mixed --dataset $O/vk.hdf5 --agent gcbc --preset cpu --seed 1 \
    --set batch_size=8 --set steps=30 --set eval_interval=30 --set eval_episodes=1 --out $O/vk-bc -q
  $T --threads 1 eval --run $O/vk-bc --episodes 1 --seed 7 --video $O/vk-bc/videos --video-episodes 1
  $T --threads 1 train --env visual-kitchen-mixed --dataset $O/vk.hdf5 --agent tempdata --preset quick --seed 1 \
    --set batch_size=8 --set tempdata.repr_steps=10 --set tempdata.model_steps=5 --set steps=30 \
    --set eval_interval=30 --set eval_episodes=1 --out $O/vk-td -q
  $T --threads 1 heatmap --run $O/td
}

# Both runs write into the same folder name: paths are recorded in configs and figure titles.
for side in old new; do
  bin=$old; [ $side = new ] && bin=$new
  [ $side = old ] && [ "${KEEP_OLD:-0}" = 1 ] && [ -d "$work/old" ] && continue
  rm -rf "$work/out" "$work/$side"
  mkdir -p "$work/out"
  jobs "$(realpath "$bin")" "$work/out" > "$work/$side.log" 2>&1
  mv "$work/out" "$work/$side"
done

cd "$work"
status=0
while read -r f; do
  if [ "$(basename "$f")" = metrics.jsonl ]; then
    cmp -s <(sed 's/"wall_s":[0-9.e+-]*//' "old/$f") <(sed 's/"wall_s":[0-9.e+-]*//' "new/$f") || { echo "differs: $f (beyond wall_s)"; status=1; }
  else
    cmp -s "old/$f" "new/$f" || { echo "differs: $f"; status=1; }
  fi
done < <(cd old && find . -type f | sort)
[ "$(cd old && find . -type f | sort)" = "$(cd new && find . -type f | sort)" ] || { echo "the two runs wrote different files"; status=1; }
count=$(cd old && find . -type f | wc -l)
[ $status = 0 ] && echo "same outputs: $count files byte-identical (metrics.jsonl up to wall_s), in $work"
exit $status
