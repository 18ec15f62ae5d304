#!/usr/bin/env bash
# Results, any object, round 7: after rounds 5 and 6 the locator still took a table's flecks and
# stripe edges for the object (0% centred on terrazzo and stripes-3): a cell's score sees only
# its 13 px receptive field. Here the zoo's round-5 votes network is fine-tuned into
# resnet64_coord_spatial_offset_context (every cell's score also sees the image's pooled
# features: "what is everywhere here" tells a fleck from the odd one out) on round 6's 222,000
# images (round 5's and the cluttered tables'; the held-out episodes stay round 5's), by
# round 5's recipe; then the same evaluations (9 fixations), into
# results/anyobject/anyobject_context/. Every stage resumes where it stopped.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/anyobject_common.sh
[ -f $R/anyobject6_cortical.h5 ] || { echo "run scripts/results_anyobject_cluttered.sh first"; exit 1; }
ARCH=resnet64_coord_spatial_offset_context fine_tune_votes $R/anyobject6_cortical.h5 \
    $R/resnet64cso_anyobject_textured.h5 $R/resnet64csoc_anyobject.h5
scripts/results_anyobject_vision.sh anyobject_context $R/resnet64csoc_anyobject.h5 \
    $R/anyobject6_cortical.h5
scripts/results_anyobject_eval.sh anyobject_context $R/resnet64csoc_anyobject.h5 --fixations 9
