#!/usr/bin/env bash
# The image tests of one any-object locator: its error on the four shipped test sets of
# results_anyobject.sh (never trained on) and on its own held-out split of the data it learnt:
#   scripts/results_anyobject_vision.sh NAME MODEL.h5 DATA.h5
# Writes results/anyobject/vision/NAME_{test_random_test,test_random_test_tables,test_cube,
# test_mesh_objects,heldout}.h5 (shipped; RESULTS.md's image table is printed from them).
# Reruns skip finished files.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/anyobject_common.sh
V=results/anyobject/vision
NAME=$1 MODEL=$2 DATA=$3
mkdir -p "$V"
for t in test_random_test test_random_test_tables test_cube test_mesh_objects; do
    [ -f "$V/${NAME}_$t.h5" ] || $RK evaluate "$MODEL" --data "$R/$t.h5" --out "$V/${NAME}_$t.h5"
done
[ -f "$V/${NAME}_heldout.h5" ] || $RK evaluate "$MODEL" --data "$DATA" --out "$V/${NAME}_heldout.h5"
