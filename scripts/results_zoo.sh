#!/usr/bin/env bash
# Results from the zoo's shipped models alone (Table V and Fig. 4 of RESULTS.md): anyone with a
# clone can rerun this (about 20 min on 2 CPU cores) and regenerate the same tables.
#   - Table V (100 episodes x 5 steps, the same seeds as results/anyobject/): the zoo's 100k
#     dynamics agent with the colour threshold and with each cube-only zoo locator. The oracle and `resnet64_retina` rows are those of
#     results/anyobject/ (the same protocol).
#   - Fig. 4: every zoo vision model on one fresh test set none of them was trained on: 2,000
#     random-exploration images of the blue cube (400 episodes, seed 60, 320x200), through the
#     zoo's 8k retina (cortex x 0.35) and downscaled to the same pixel budget.
# Writes evaluation artifacts into results/zoo/ (shipped); `make results-tables` prints the
# tables from them. Reruns skip finished files.
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
Z=model_cards
A=$Z/ddpg_dynamics/ddpg_dynamics.h5
OUT=results/zoo
D=runs/results/zoo
mkdir -p "$OUT" "$D"
E="--width 320 --height 200 --episodes 100 --steps 5"
run() {  # run OUT_FILE ARGS...: one evaluation, unless its artifact exists
    local out=$OUT/$1; shift
    [ -f "$out" ] || $RK evaluate "$@" --out "$out"
}
run tablev_threshold.h5 $A --locator threshold $E
run tablev_resnet128_retina.h5 $A --locator vision --vision $Z/resnet128_retina/resnet128_retina.h5 $E
run tablev_resnet64_downscale.h5 $A --locator vision --vision $Z/resnet64_downscale/resnet64_downscale.h5 $E
# (The zoo's ddpg_resnet64_features, 4k steps, cannot run: the ResNet it was trained on was not
# kept. Issue #14 replaces it with agents trained at the paper's scale.)
# The fresh test set: camera images first, then both inputs from the same frames.
[ -f $D/test_images.h5 ] || $RK collect --n 2000 --seed 60 --width 320 --height 200 \
    --workers 2 --out $D/test_images.h5 --resume
# The zoo's cube-only retina models carry the retina they were trained with: the shipped 8k
# tessellation, seed 0, for 320x200 (the any-object model's is built the same way).
[ -f $D/retina.h5 ] || $RK retina build --nodes 8000 --seed 0 --width 320 --height 200 --out $D/retina.h5
[ -f $D/test_cortical.h5 ] || $RK convert $D/test_images.h5 --retina $D/retina.h5 --scale 0.35 \
    --out $D/test_cortical.h5 --resume
[ -f $D/test_downscale.h5 ] || $RK convert $D/test_images.h5 --downscale --like $D/test_cortical.h5 \
    --out $D/test_downscale.h5 --resume
for m in resnet64_retina resnet128_retina resnet64_retina_anyobject; do
    run vision_$m.h5 $Z/$m/$m.h5 --data $D/test_cortical.h5 --figures docs/results/zoo/$m
done
run vision_resnet64_downscale.h5 $Z/resnet64_downscale/resnet64_downscale.h5 --data $D/test_downscale.h5 \
    --figures docs/results/zoo/resnet64_downscale
