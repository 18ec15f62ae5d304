#!/usr/bin/env bash
# Results, any object, round 9: the zoo's round-5 locator (results_anyobject_textured.sh),
# unchanged, with 25 fixations per frame as round 8, and a second wrist camera beside the
# first (`evaluate --stereo 0.075`: the table 24 px apart in the two 320x200 views, an 8.6 cm
# baseline). What does not move with the table stands up from it; the network sees each frame
# with the table smoothed flat around that (retinakit/vision/stereo.py). The settings were
# chosen on random-train shapes (trained on) on the default and the cluttered tables (the
# training tables; never terrazzo nor the shipped test textures) by
# scripts/anyobject_stereo_probe.py (results/anyobject/stereo_probe.json), then run once through
# the same evaluations as every round, into results/anyobject/anyobject_stereo/.
#   scripts/results_anyobject_stereo.sh     (about 80 min on 2 CPU cores; reruns skip finished files)
set -euo pipefail
cd "$(dirname "$0")/.."
Z=model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5
scripts/results_anyobject_eval.sh anyobject_stereo $Z --fixations 25 --stereo 0.075
# The zoo card with these evaluations beside round 8's (the same network: only how it is used
# changes). `zoo add` writes the zoo's copy of the model it reads: give it a copy of the zoo's file.
source scripts/anyobject_common.sh
mkdir -p $R
M=$R/resnet64cso_anyobject_textured_zoo.h5
cp $Z $M
V=results/anyobject/vision
F=results/anyobject/anyobject_textured_fix25
S=results/anyobject/anyobject_stereo
$RK zoo add resnet64_retina_anyobject $M \
    -e $V/anyobject_textured_test_random_test.h5 -e $V/anyobject_textured_heldout.h5 \
    -e $S/objects.h5 -e $S/tables.h5 -e $F/objects.h5 -e $F/tables.h5 \
    --description "ResNet64-coord with a spatial soft-argmax head and offset votes \
(resnet64_coord_spatial_offset) on 8k-retina cortical images (320x200 camera, cortex x 0.35), \
domain-randomised: objects, colours, tables (generated per episode), light, camera height; \
182,000 random + guided images, 40,000 of them on a generated texture every episode. As a \
locator, use it with 25 fixations per frame (evaluate --locator vision --fixations 25: 25 \
retina passes and one batched forward per frame; --fixations 9 costs a third), and on tables \
with object-like patterns (flecks, stripes) with a second wrist camera (--stereo 0.075: the \
table smoothed flat around what stands up from it; one more render per frame)"
.venv/bin/python scripts/results_anyobject_tables.py --write
