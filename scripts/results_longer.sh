#!/usr/bin/env bash
# Results, stage 4: ResNet64 on the same cortical images for 30 epochs (2 threads), and its
# Table V row. Runs after results_vision.sh and the 100k dynamics agent.
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
R=runs/results
$RK train-vision $R/cortical.h5 --arch resnet64 --epochs 30 --seed 0 --num-threads 2 \
    --out $R/resnet64_retina_e30.h5 --resume
$RK evaluate --force $R/resnet64_retina_e30.h5 --data $R/cortical.h5 --out $R/resnet64_retina_e30_eval.h5 \
    --figures $R/figures/resnet64_retina_e30
$RK evaluate --force $R/agent_dynamics.h5 --locator vision --vision $R/resnet64_retina_e30.h5 \
    --width 320 --height 200 --episodes 100 --steps 5 --out $R/tablev_resnet64_retina_e30.h5
