#!/usr/bin/env bash
# Issue #57: TD3 and SAC (train-agent --algo) beside DDPG on the dynamics state (oracle (u, v)),
# by the Fig. 8 protocol of scripts/results_fig8.sh: 100k steps, a curve point of 20 noiseless
# episodes every 5k steps, 2k warm-up steps, seeds 0, 1, 2; then Table V (100 episodes x 5 steps,
# the same episode seeds as every row, 320x200 camera) of each seed's final agent and of its
# best snapshot. One run per algorithm and seed, one at a time (seed 0 of each first).
#   scripts/results_algos.sh                   (ALGOS="td3 sac" SEEDS="0 1 2" R=runs/results/algos)
#   ALGOS=ddpg scripts/results_algos.sh        (DDPG's own seeds by the same script)
#   STEPS=300 SEEDS=0 R=/tmp/algos_smoke scripts/results_algos.sh      (a smoke run)
# Resumable: rerun after a kill and the run in progress continues from its checkpoint
# (R/NAME.h5.checkpoint); finished runs and evaluations are skipped. Then
#   .venv/bin/python scripts/algos_tables.py R      (the table and R/algos_curves.png)
set -euo pipefail
cd "$(dirname "$0")/.."
RK=${RK:-.venv/bin/retinakit}
STEPS=${STEPS:-100000}
SEEDS=${SEEDS:-0 1 2}
ALGOS=${ALGOS:-td3 sac}
R=${R:-runs/results/algos}
THREADS=${THREADS:-1}
mkdir -p "$R"
export OMP_NUM_THREADS=$THREADS OMP_WAIT_POLICY=PASSIVE
CAM="--width 320 --height 200"
COMMON="--steps $STEPS --eval-every $((STEPS / 20)) --learning-starts $((STEPS / 50))"
for seed in $SEEDS; do
    for algo in $ALGOS; do
        name=${algo}_seed$seed
        echo "$(date -u +%FT%TZ) $name"
        [ -f "$R/$name.h5" ] || $RK train-agent --algo "$algo" --state dynamics --seed "$seed" \
            $COMMON --threads "$THREADS" --out "$R/$name.h5" --resume
        [ -f "$R/tablev_$name.h5" ] || $RK evaluate "$R/$name.h5" $CAM --episodes 100 --steps 5 \
            --out "$R/tablev_$name.h5"
        [ -f "$R/tablev_best_$name.h5" ] || $RK evaluate "$R/$name.h5" $CAM --episodes 100 \
            --steps 5 --snapshot best --out "$R/tablev_best_$name.h5"
    done
done
echo "$(date -u +%FT%TZ) done"
