#!/usr/bin/env bash
# Results, stage 2: ResNet128, a feature-state agent, and every Table V / generalisation row.
set -uo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
R=runs/results
export OMP_WAIT_POLICY=PASSIVE
E="--width 320 --height 200 --episodes 100 --steps 5"
( time $RK train-vision $R/cortical.h5 --arch resnet128 --epochs 10 --seed 0 --num-threads 1 --out $R/resnet128_retina.h5 --resume ) > $R/train_resnet128.log 2>&1 &
( time $RK train-agent --state features --vision $R/resnet64_retina.h5 --width 320 --height 200 --steps 4000 --learning-starts 1000 --eval-every 1000 --eval-episodes 10 --seed 0 --threads 1 --out $R/agent_features.h5 --resume ) > $R/agent_features.log 2>&1 &
wait
$RK evaluate --force $R/resnet128_retina.h5 --data $R/cortical.h5 --out $R/resnet128_retina_eval.h5 --figures $R/figures/resnet128_retina
$RK evaluate --force $R/agent_features.h5 $E --out $R/agent_features_eval.h5
