#!/usr/bin/env bash
# Results, any object, round 3b: the spatial heads' Table V misses come near the image centre,
# where the object ends up beside the gripper's shadow under the default light (RESULTS.md, "Any
# object"). 12,000 more agent-guided images (most of an episode is near the centre) with every
# factor randomised but the light (the default light, as Table V has it), merged with round 2's
# 130,000, and the zoo's votes model (results_anyobject_spatial.sh) fine-tuned one epoch on all
# of it at lr 0.001; then the same evaluations into results/anyobject/anyobject_centre/.
# Every stage resumes where it stopped.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/anyobject_common.sh
[ -f $R/resnet64cso_anyobject.h5 ] || { echo "run scripts/results_anyobject_spatial.sh first"; exit 1; }
$RK collect --n 12000 --seed 23 $C --randomise objects,colours,table,camera --table procedural \
    --policy $A --policy-fraction 1 --out $R/centre_guided_cortical.h5 --resume
[ -f $R/anyobject4_cortical.h5 ] || $RK merge $R/anyobject3_cortical.h5 \
    $R/centre_guided_cortical.h5 --out $R/anyobject4_cortical.h5
$RK train-vision $R/anyobject4_cortical.h5 --arch resnet64_coord_spatial_offset \
    --init-from $R/resnet64cso_anyobject.h5 --epochs 1 --lr 0.001 --lr-patience 2 \
    --precision bf16 --cache-max-mb 2048 --seed 0 --out $R/resnet64cso_anyobject2.h5 --resume
scripts/results_anyobject_vision.sh anyobject_centre $R/resnet64cso_anyobject2.h5 \
    $R/anyobject4_cortical.h5
scripts/results_anyobject_eval.sh anyobject_centre $R/resnet64cso_anyobject2.h5
