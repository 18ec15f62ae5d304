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
# The zoo card with these evaluations (the same network: only how it is used changes).
zoo_card
