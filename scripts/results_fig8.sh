#!/usr/bin/env bash
# Results, Fig. 8 (issue #14): DDPG on the low state, on ResNet64 features and on ResNet128
# features (the zoo's cube-only ResNets on the 8k retina, 320x200 camera), 100k steps each, three
# seeds per state (the same seeds for exploration noise, cube spawns and initial weights: the
# paper's fairness rule), then Table V (100 episodes x 5 steps) of each state's primary seed,
# plus one run of the mixed state features+uv, one on the any-object ResNet64's features and one
# on the ResNet128's features standardised (--standardise-features).
#   scripts/results_fig8.sh            (STEPS=300 SEEDS=0 scripts/results_fig8.sh: a smoke run)
#   BACKEND=ray scripts/results_fig8.sh    (the seeds of a run train at once, one Ray worker per
#                                           free CPU; the same agents, only sooner)
#   BACKEND=ray TASK_CPUS=0.66 scripts/results_fig8.sh
#                                          (three seeds at once on two cores: a features step
#                                           does not keep two cores busy; earlier runs here took
#                                           under twice a lone seed's time for three at once)
# Agents go to runs/results/fig8/ (resumable: rerun after a kill and each run continues from its
# checkpoint), evaluations and training records to results/fig8/ (shipped; RESULTS.md's Fig. 8
# section is printed from them by scripts/results_fig8_tables.py).
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
Z=model_cards
STEPS=${STEPS:-100000}
SEEDS=${SEEDS:-0,1,2}
R=${R:-runs/results/fig8}
BACKEND=${BACKEND:-local}
TASK_CPUS=${TASK_CPUS:-1}  # with BACKEND=ray: CPUs reserved per seed (train-agent --task-cpus)
OUT=${OUT:-results/fig8}
mkdir -p "$R" "$OUT"
export OMP_WAIT_POLICY=PASSIVE
CAM="--width 320 --height 200"
COMMON="--steps $STEPS --eval-every $((STEPS / 20)) --learning-starts $((STEPS / 50))"
train() {  # train NAME ARGS...: one (multi-seed) training run, resumed where it stopped, then
    # its curves and wall times into $OUT/training_NAME.json (the agent itself stays in $R).
    # A run whose record and Table V are shipped is done: a fresh clone does not train it again
    # (delete both files to redo it).
    local name=$1; shift
    [ -f "$OUT/training_$name.json" ] && [ -f "$OUT/tablev_$name.h5" ] && return 0
    [ -f "$R/$name.h5" ] || $RK train-agent $COMMON "$@" --backend "$BACKEND" \
        --task-cpus "$TASK_CPUS" --out "$R/$name.h5" --resume
    local agent out
    agent=$(realpath "$R/$name.h5") out=$(realpath "$OUT")  # before the cd below
    [ -f "$OUT/training_$name.json" ] || (cd scripts && ../.venv/bin/python results_fig8_tables.py \
        --extract "$agent" "$out")
}
evaluate() {  # evaluate NAME ARGS...: Table V of the run's primary seed, its final agent and,
    # where the agent has one (trained since train-agent kept it), its best snapshot: the
    # agent at its best curve point (the curve's episodes are not Table V's)
    local name=$1; shift
    [ -f "$OUT/tablev_$name.h5" ] || $RK evaluate "$R/$name.h5" $CAM --episodes 100 --steps 5 \
        "$@" --out "$OUT/tablev_$name.h5"
    if [ ! -f "$OUT/tablev_best_$name.h5" ] && [ -f "$R/$name.h5" ] \
        && .venv/bin/python -c "import sys, h5py
with h5py.File(sys.argv[1]) as f: sys.exit(not any('best' in s for s in f['agents'].values()))" \
            "$R/$name.h5"; then
        $RK evaluate "$R/$name.h5" $CAM --episodes 100 --steps 5 --snapshot best "$@" \
            --out "$OUT/tablev_best_$name.h5"
    fi
}
train dynamics --state dynamics --seeds "$SEEDS"
evaluate dynamics
for m in resnet64_retina resnet128_retina; do
    train "features_$m" --state features --vision $Z/$m/$m.h5 $CAM --seeds "$SEEDS"
    evaluate "features_$m"
done
train features_uv_resnet64_retina --state features+uv --vision $Z/resnet64_retina/resnet64_retina.h5 \
    $CAM --seed "${SEEDS%%,*}"
evaluate features_uv_resnet64_retina
train features_resnet64_retina_anyobject --state features \
    --vision $Z/resnet64_retina_anyobject/resnet64_retina_anyobject.h5 $CAM --seed "${SEEDS%%,*}"
evaluate features_resnet64_retina_anyobject
# The zoo's ResNet128 features standardised by the running mean/std (its features are not
# centred around 0), one seed. The shipped run used the zoo's earlier ResNet128 (trained
# without --precise-bn); deleting its two files trains it again on today's.
train features_std_resnet128_retina --state features --standardise-features \
    --vision $Z/resnet128_retina/resnet128_retina.h5 $CAM --seed "${SEEDS%%,*}"
evaluate features_std_resnet128_retina
