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
# changes), then the tables.
source scripts/anyobject_common.sh
zoo_card
.venv/bin/python scripts/results_anyobject_tables.py --write
