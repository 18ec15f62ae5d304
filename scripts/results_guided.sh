#!/usr/bin/env bash
# Results, stage 6: data where the agent looks. Random exploration puts 1 sample in 14 within
# 0.2 of the image centre, but after its first move the agent asks the locator about nothing
# else. 5,000 images of episodes guided by the 100k dynamics agent (its action + noise sigma
# 0.05; 10% are resets, the rest near the centre) are merged with the 12,500 random-exploration
# images of results_large.sh; ResNet64 is trained on the mix by the paper's recipe (patience
# 10), evaluated per input (the random-exploration held-out episodes are the paper's test set)
# and run as the agent's locator (Table V). Runs after results_large.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
R=runs/results/large
A=runs/results/agent_dynamics.h5
export OMP_WAIT_POLICY=PASSIVE
$RK collect --n 5000 --seed 3 --width 320 --height 200 --workers 2 --policy $A \
    --policy-fraction 1 --retina $R/retina.h5 --scale 0.35 --out $R/guided_cortical.h5 --resume
[ -f $R/mixed_cortical.h5 ] || $RK merge $R/cortical.h5 $R/guided_cortical.h5 --out $R/mixed_cortical.h5
$RK train-vision $R/mixed_cortical.h5 --arch resnet64 --epochs 55 --lr-patience 10 \
    --precision bf16 --seed 0 --out $R/resnet64_mixed.h5 --resume
$RK evaluate --force $R/resnet64_mixed.h5 --data $R/mixed_cortical.h5 --out $R/resnet64_mixed_eval.h5 \
    --figures $R/figures/resnet64_mixed
$RK evaluate --force $A --locator vision --vision $R/resnet64_mixed.h5 --width 320 --height 200 \
    --episodes 100 --steps 5 --out $R/tablev_resnet64_mixed.h5 \
    --video $R/figures/agent_vision_mixed.png
# More of the same: 10,000 further guided images (seed 4), all three files merged (the first two
# are resnet64_mixed's data, so its held-out images stay held out), and resnet64_mixed
# fine-tuned on the lot at lr 0.001 (patience 3).
$RK collect --n 10000 --seed 4 --width 320 --height 200 --workers 2 --policy $A \
    --policy-fraction 1 --retina $R/retina.h5 --scale 0.35 --out $R/guided2_cortical.h5 --resume
[ -f $R/mixed2_cortical.h5 ] || $RK merge $R/cortical.h5 $R/guided_cortical.h5 \
    $R/guided2_cortical.h5 --out $R/mixed2_cortical.h5
$RK train-vision $R/mixed2_cortical.h5 --arch resnet64 --init-from $R/resnet64_mixed.h5 \
    --epochs 24 --lr 0.001 --lr-patience 3 --precision bf16 --seed 0 \
    --out $R/resnet64_mixed2.h5 --resume
$RK evaluate --force $R/resnet64_mixed2.h5 --data $R/mixed2_cortical.h5 \
    --out $R/resnet64_mixed2_eval.h5 --figures $R/figures/resnet64_mixed2
$RK evaluate --force $A --locator vision --vision $R/resnet64_mixed2.h5 --width 320 --height 200 \
    --episodes 100 --steps 5 --out $R/tablev_resnet64_mixed2.h5 \
    --video $R/figures/agent_vision_mixed2.png
# The generalisation runs of results_tablev.sh again, with this locator.
E="--width 320 --height 200 --episodes 100 --steps 5"
for o in duck teddy; do
    $RK evaluate --force $A --locator vision --vision $R/resnet64_mixed2.h5 $E --object $o \
        --out $R/gen_${o}_mixed2.h5
done
$RK evaluate --force $A --locator vision --vision $R/resnet64_mixed2.h5 $E --second-object cube \
    --out $R/gen_two_cubes_mixed2.h5 --video $R/figures/agent_two_cubes_mixed2.png
