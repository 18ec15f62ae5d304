#!/usr/bin/env bash
# Results, any object, round 8: the zoo's round-5 locator (results_anyobject_textured.sh),
# unchanged, looking at every frame from 25 fixations (a 5 x 5 grid 10 px apart:
# `evaluate --fixations 25`) instead of 9. Chosen on random-train episodes (shapes it trained
# on), never on the test objects: `evaluate ... --object random-train --fixations 25` centred 89%
# where 9 fixations centred 87% (the random-train rows of the Table V comparison). Then the same
# evaluations as every round, into results/anyobject/anyobject_textured_fix25/, and the zoo card
# regenerated with them (the same network: only how it is used changes).
#   scripts/results_anyobject_fix25.sh     (about 70 min on 2 CPU cores; reruns skip finished files)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/anyobject_common.sh
Z=model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5
scripts/results_anyobject_eval.sh anyobject_textured_fix25 $Z --fixations 25
# `zoo add` writes the zoo's copy of the model it reads: give it a copy of the zoo's file
mkdir -p $R
M=$R/resnet64cso_anyobject_textured_zoo.h5
cp $Z $M
V=results/anyobject/vision
E=results/anyobject/anyobject_textured
F=results/anyobject/anyobject_textured_fix25
$RK zoo add resnet64_retina_anyobject $M \
    -e $V/anyobject_textured_test_random_test.h5 -e $V/anyobject_textured_heldout.h5 \
    -e $F/objects.h5 -e $F/tables.h5 -e $E/objects.h5 -e $E/tables.h5 \
    --description "ResNet64-coord with a spatial soft-argmax head and offset votes \
(resnet64_coord_spatial_offset) on 8k-retina cortical images (320x200 camera, cortex x 0.35), \
domain-randomised: objects, colours, tables (generated per episode), light, camera height; \
182,000 random + guided images, 40,000 of them on a generated texture every episode. As a \
locator, use it with 25 fixations per frame (evaluate --locator vision --fixations 25: 25 \
retina passes and one batched forward per frame; --fixations 9 costs a third)"
