#!/usr/bin/env bash
# Results, stage 5: the largest dataset that fits this machine's time. 12,500 images (10,000
# train / 2,500 held out), ResNet64 on cortical images and on the downscaled baseline, 30 epochs
# in bf16 mixed precision with the learning rate dropping after 3 epochs without progress, then
# their Table V rows with the 100k dynamics agent. Runs after the other results scripts.
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
R=runs/results/large
A=runs/results/agent_dynamics.h5
E="--width 320 --height 200 --episodes 100 --steps 5"
T="--arch resnet64 --epochs 30 --lr-patience 3 --precision bf16 --seed 0"
export OMP_WAIT_POLICY=PASSIVE
mkdir -p $R
$RK retina build --nodes 8000 --seed 0 --width 320 --height 200 --out $R/retina.h5
$RK collect --n 12500 --seed 2 --width 320 --height 200 --workers 2 --out $R/images.h5 --resume
$RK convert $R/images.h5 --retina $R/retina.h5 --scale 0.35 --out $R/cortical.h5 --resume
$RK convert $R/images.h5 --downscale --like $R/cortical.h5 --out $R/downscaled.h5 --resume
$RK train-vision $R/cortical.h5 $T --out $R/resnet64_retina.h5 --resume
$RK train-vision $R/downscaled.h5 $T --out $R/resnet64_downscale.h5 --resume
for m in retina downscale; do
    data=$R/cortical.h5; [ $m = downscale ] && data=$R/downscaled.h5
    $RK evaluate $R/resnet64_$m.h5 --data $data --out $R/resnet64_${m}_eval.h5 \
        --figures $R/figures/resnet64_$m
    $RK evaluate $A --locator vision --vision $R/resnet64_$m.h5 $E --out $R/tablev_resnet64_$m.h5 \
        --video $R/figures/agent_vision_$m.png
done
