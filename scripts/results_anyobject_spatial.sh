#!/usr/bin/env bash
# Results, any object, third round: the same 130,000 randomised images as round 2
# (results_anyobject_procedural.sh), the same convolutions (round 2's final model), new heads.
# Round 2's pooled regression head centred almost nothing on unseen table textures: on their
# images its error was ~0.14, on textured tables of its own training families ~0.15. The
# soft-argmax head (`resnet64_coord_spatial`, vision/models.py) scores every conv3 cell and reads
# (u, v) off the retina's geometry; `resnet64_coord_spatial_offset` adds each cell's vote for the
# object's bounding-box centre. Each step is fine-tuned from the one before (round 2's split, its
# held-out rows), then evaluated as every round is, into results/anyobject/NAME/ and
# results/anyobject/vision/NAME_*. Every stage resumes where it stopped.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/anyobject_common.sh
DATA=$R/anyobject3_cortical.h5
[ -f $R/resnet64c_anyobject4.h5 ] || { echo "run scripts/results_anyobject_procedural.sh first"; exit 1; }
step() {  # step NAME ARCH FROM EPOCHS LR OUT: fine-tune OUT from FROM, then its evaluations
    local name=$1 arch=$2 from=$3 epochs=$4 lr=$5 out=$6
    $RK train-vision $DATA --arch "$arch" --init-from "$from" --epochs "$epochs" --lr "$lr" \
        --lr-patience "$((epochs > 2 ? 0 : 2))" --precision bf16 --cache-max-mb 2048 --seed 0 \
        --out "$out" --resume
    scripts/results_anyobject_vision.sh "$name" "$out" $DATA
    scripts/results_anyobject_eval.sh "$name" "$out"
}
# The soft-argmax head, 5 epochs at lr 0.01 (the rate drops at the first epoch without gain).
step anyobject_spatial resnet64_coord_spatial $R/resnet64c_anyobject4.h5 5 0.01 \
    $R/resnet64cs_anyobject.h5
# Two epochs at lr 0.001 (as round 2: the low rate takes off the last bias near the centre).
step anyobject_spatial_ft resnet64_coord_spatial $R/resnet64cs_anyobject.h5 2 0.001 \
    $R/resnet64cs_anyobject2.h5
# Offset votes from zero (the soft-argmax kept), 2 epochs at lr 0.002.
step anyobject_votes resnet64_coord_spatial_offset $R/resnet64cs_anyobject2.h5 2 0.002 \
    $R/resnet64cso_anyobject.h5
# Better than round 2 on the blue cube, the teddy, cubes of every colour, unseen tables and every
# default-table image test (not on the random_urdfs): the zoo's any-object locator from now on.
V=results/anyobject/vision
E=results/anyobject/anyobject_votes
$RK zoo add resnet64_retina_anyobject $R/resnet64cso_anyobject.h5 \
    -e $V/anyobject_votes_test_random_test.h5 -e $V/anyobject_votes_heldout.h5 \
    -e $E/objects.h5 -e $E/tables.h5 \
    --description "ResNet64-coord with a spatial soft-argmax head and offset votes \
(resnet64_coord_spatial_offset) on 8k-retina cortical images (320x200 camera, cortex x 0.35), \
domain-randomised: objects, colours, tables (generated per episode), light, camera height; \
130,000 random + guided images"
