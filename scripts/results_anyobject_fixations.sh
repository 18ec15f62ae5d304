#!/usr/bin/env bash
# Results, any object, round 4: the zoo's votes model (results_anyobject_spatial.sh), unchanged,
# looking at every frame from 9 fixations (a 3 x 3 grid 10 px apart: `evaluate --fixations 9`,
# retinakit/vision/fixations.py) instead of one. The spacing was chosen on images of random-train
# objects (shapes it trained on), never on the test objects. Same evaluations as every round,
# into results/anyobject/anyobject_votes_fix9/, then the zoo card regenerated with them.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/anyobject_common.sh
M=$R/resnet64cso_anyobject.h5
[ -f $M ] || { echo "run scripts/results_anyobject_spatial.sh first"; exit 1; }
scripts/results_anyobject_eval.sh anyobject_votes_fix9 $M --fixations 9
V=results/anyobject/vision
E=results/anyobject/anyobject_votes
F=results/anyobject/anyobject_votes_fix9
$RK zoo add resnet64_retina_anyobject $M \
    -e $V/anyobject_votes_test_random_test.h5 -e $V/anyobject_votes_heldout.h5 \
    -e $F/objects.h5 -e $F/tables.h5 -e $E/objects.h5 -e $E/tables.h5 \
    --description "ResNet64-coord with a spatial soft-argmax head and offset votes \
(resnet64_coord_spatial_offset) on 8k-retina cortical images (320x200 camera, cortex x 0.35), \
domain-randomised: objects, colours, tables (generated per episode), light, camera height; \
130,000 random + guided images. As a locator, use it with 9 fixations per frame \
(evaluate --locator vision --fixations 9): unseen objects are centred far more often"
