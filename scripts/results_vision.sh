#!/usr/bin/env bash
# Results run for RESULTS.md: ResNet64 on cortical images vs the downscaled baseline.
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
R=runs/results
export OMP_WAIT_POLICY=PASSIVE
[ -f $R/retina.h5 ] || $RK retina build --nodes 8000 --seed 0 --width 320 --height 200 --out $R/retina.h5
$RK collect --n 3000 --seed 1 --width 320 --height 200 --workers 1 --out $R/images.h5 --resume
$RK convert $R/images.h5 --retina $R/retina.h5 --scale 0.35 --out $R/cortical.h5 --resume
$RK convert $R/images.h5 --downscale --like $R/cortical.h5 --out $R/downscaled.h5 --resume
$RK retina show $R/retina.h5 --image $R/images.h5 --index 7 --scale 0.35 --out $R/figures/retina.png
( time $RK train-vision $R/cortical.h5 --arch resnet64 --epochs 10 --seed 0 --num-threads 1 --out $R/resnet64_retina.h5 --resume ) > $R/train_retina.log 2>&1 &
( time $RK train-vision $R/downscaled.h5 --arch resnet64 --epochs 10 --seed 0 --num-threads 1 --out $R/resnet64_downscale.h5 --resume ) > $R/train_downscale.log 2>&1 &
wait
$RK evaluate --force $R/resnet64_retina.h5 --data $R/cortical.h5 --out $R/resnet64_retina_eval.h5 --figures $R/figures/resnet64_retina
$RK evaluate --force $R/resnet64_downscale.h5 --data $R/downscaled.h5 --out $R/resnet64_downscale_eval.h5 --figures $R/figures/resnet64_downscale
