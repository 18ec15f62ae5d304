#!/usr/bin/env bash
# Results, stage 5: the largest dataset that fits this machine's time. 12,500 images (10,000
# train / 2,500 held out by episode), ResNet64 in bf16 mixed precision on cortical images at
# scale 0.35 (42x76, 30 epochs, lr ÷10 after 3 epochs without progress), the downscaled
# baseline of the same size and recipe, and at the paper's scale 0.7 (82x146: as many pixels
# as the 8k retina has nodes; 10 epochs, patience 2), each evaluated and run as the locator of the 100k dynamics agent (Table V). Runs after the other
# results scripts (it needs runs/results/agent_dynamics.h5).
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
R=runs/results/large
A=runs/results/agent_dynamics.h5
E="--width 320 --height 200 --episodes 100 --steps 5"
export OMP_WAIT_POLICY=PASSIVE
mkdir -p $R
[ -f $R/retina.h5 ] || $RK retina build --nodes 8000 --seed 0 --width 320 --height 200 --out $R/retina.h5
$RK collect --n 12500 --seed 2 --width 320 --height 200 --workers 2 --out $R/images.h5 --resume
$RK convert $R/images.h5 --retina $R/retina.h5 --scale 0.35 --out $R/cortical.h5 --resume
$RK convert $R/images.h5 --retina $R/retina.h5 --scale 0.7 --out $R/cortical_s07.h5 --resume
$RK convert $R/images.h5 --downscale --like $R/cortical.h5 --out $R/downscaled.h5 --resume
$RK train-vision $R/cortical.h5 --arch resnet64 --epochs 30 --lr-patience 3 --precision bf16 \
    --seed 0 --out $R/resnet64_retina.h5 --resume
$RK train-vision $R/downscaled.h5 --arch resnet64 --epochs 30 --lr-patience 3 --precision bf16 \
    --seed 0 --out $R/resnet64_downscale.h5 --resume
$RK train-vision $R/cortical_s07.h5 --arch resnet64 --epochs 10 --lr-patience 2 --precision bf16 \
    --seed 0 --out $R/resnet64_retina_s07.h5 --resume
for m in resnet64_retina resnet64_downscale resnet64_retina_s07; do
    data=$R/cortical.h5
    [ $m = resnet64_downscale ] && data=$R/downscaled.h5
    [ $m = resnet64_retina_s07 ] && data=$R/cortical_s07.h5
    $RK evaluate --force $R/$m.h5 --data $data --out $R/${m}_eval.h5 --figures $R/figures/$m
    $RK evaluate --force $A --locator vision --vision $R/$m.h5 $E --out $R/tablev_$m.h5 \
        --video $R/figures/agent_vision_$m.png
done
