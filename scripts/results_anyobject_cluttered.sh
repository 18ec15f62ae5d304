#!/usr/bin/env bash
# Results, any object, round 6: after round 5 the zoo's any-object locator centred 45% of
# random-test objects on the unseen tables, and 0% on terrazzo (flecks the size of an object
# over a flat ground) and on wide high-contrast stripes. What a table holds that the object
# could be taken for had never been in its training: here 40,000 more images on `--table
# cluttered` (half of them generic flat shapes of an object's size, ellipses, rectangles and
# polygons of any colour, strewn over a flat colour or a generated texture; half as round 5's
# `textured`; terrazzo itself never), random and agent-guided, merged with round 5's 182,000,
# and round 5's model fine-tuned on all of it; then the same evaluations (9 fixations), into
# results/anyobject/anyobject_cluttered/. Every stage resumes where it stopped.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/anyobject_common.sh
[ -f $R/anyobject5_cortical.h5 ] || { echo "run scripts/results_anyobject_textured.sh first"; exit 1; }
more_table_data cluttered 26 cluttered
[ -f $R/anyobject6_cortical.h5 ] || $RK merge $R/anyobject5_cortical.h5 \
    $R/cluttered_random_cortical.h5 $R/cluttered_guided_cortical.h5 --out $R/anyobject6_cortical.h5
fine_tune_votes $R/anyobject6_cortical.h5 $R/resnet64cso_anyobject_textured.h5 \
    $R/resnet64cso_anyobject_cluttered.h5
scripts/results_anyobject_vision.sh anyobject_cluttered $R/resnet64cso_anyobject_cluttered.h5 \
    $R/anyobject6_cortical.h5
scripts/results_anyobject_eval.sh anyobject_cluttered $R/resnet64cso_anyobject_cluttered.h5 \
    --fixations 9
