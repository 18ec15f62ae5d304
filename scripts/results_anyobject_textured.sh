#!/usr/bin/env bash
# Results, any object, round 5: the zoo's any-object locator still misses on busy tables. Probed
# near the image centre (random-test objects within 2 cm of it, 9 fixations), it found them
# within 0.05 on 0-56% of the frames on fresh textures of its own training families, not only
# on the unseen ones, against 98% on the default table: too few textured-table images (about a
# quarter of its 142,000), not a gap between seen and unseen families. Here 40,000 more images
# where every table top is a texture generated for its episode (`--table textured`: the training
# families plus two generic ones, cells and lines; terrazzo, the test-only family, never),
# random and agent-guided, merged with round 3b's 142,000, and the zoo's votes model
# (results_anyobject_spatial.sh) fine-tuned on all of it; then the same evaluations (9
# fixations), into results/anyobject/anyobject_textured/. Every stage resumes where it stopped.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/anyobject_common.sh
[ -f $R/anyobject4_cortical.h5 ] || { echo "run scripts/results_anyobject_centre.sh first"; exit 1; }
more_table_data textured 24 textured
[ -f $R/anyobject5_cortical.h5 ] || $RK merge $R/anyobject4_cortical.h5 \
    $R/textured_random_cortical.h5 $R/textured_guided_cortical.h5 --out $R/anyobject5_cortical.h5
fine_tune_votes $R/anyobject5_cortical.h5 $R/resnet64cso_anyobject.h5 \
    $R/resnet64cso_anyobject_textured.h5
scripts/results_anyobject_vision.sh anyobject_textured $R/resnet64cso_anyobject_textured.h5 \
    $R/anyobject5_cortical.h5
scripts/results_anyobject_eval.sh anyobject_textured $R/resnet64cso_anyobject_textured.h5 \
    --fixations 9
# Better than round 4 on every image test, the duck, every cube colour and the unseen tables
# (RESULTS.md; random-test on the default table one episode lower): the zoo's any-object
# locator from now on, used with 9 fixations.
V=results/anyobject/vision
E=results/anyobject/anyobject_textured
$RK zoo add resnet64_retina_anyobject $R/resnet64cso_anyobject_textured.h5 \
    -e $V/anyobject_textured_test_random_test.h5 -e $V/anyobject_textured_heldout.h5 \
    -e $E/objects.h5 -e $E/tables.h5 \
    --description "ResNet64-coord with a spatial soft-argmax head and offset votes \
(resnet64_coord_spatial_offset) on 8k-retina cortical images (320x200 camera, cortex x 0.35), \
domain-randomised: objects, colours, tables (generated per episode), light, camera height; \
182,000 random + guided images, 40,000 of them on a generated texture every episode. As a \
locator, use it with 9 fixations per frame (evaluate --locator vision --fixations 9)"
# Pictures of the zoo locator's misses (RESULTS.md), replayed from the shipped evaluations:
# unseen shapes on the default table, and on the unseen tables (the first 8).
G=docs/results/anyobject
Z=model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5
[ -f $G/failures_random_test.png ] || .venv/bin/python scripts/anyobject_failures.py \
    $E/objects.h5 --group random-test --vision $Z --out $G/failures_random_test.png
[ -f $G/failures_random_test_unseen_tables.png ] || .venv/bin/python scripts/anyobject_failures.py \
    $E/tables.h5 --group random-test --vision $Z --max 8 \
    --out $G/failures_random_test_unseen_tables.png
# How far the recorded centre (bounding box) is from the silhouette's centroid (RESULTS.md).
[ -f results/anyobject/centre_probe.json ] || .venv/bin/python scripts/anyobject_centre_probe.py \
    --out results/anyobject/centre_probe.json
