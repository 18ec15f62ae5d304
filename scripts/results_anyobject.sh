#!/usr/bin/env bash
# Results, any object (issue "Any object"): a locator trained by domain randomisation.
# Every episode draws its target from the train pool (procedural primitives + the 800
# random_urdfs of random-train), its colours, table top (the default wood, a shipped training
# texture or a flat colour), light and camera height from its seed. 30,000 random-exploration
# images and 15,000 from episodes guided by the zoo's dynamics agent (as the cube run did), at
# 320x200 through the 8k retina (cortex x 0.35, the cube locator's geometry); ResNet64 with
# coordinate input channels (resnet64_coord, CoordConv) by the paper's recipe (SGD 0.01,
# momentum 0.9, batch 32, lr / 10 on a plateau: patience 4 to fit the CPU's time), bf16, from
# scratch. Why not the plain ResNet64: from scratch it was at validation MSE 0.047 after 5
# epochs (the mean predictor: 0.123) and still could not find the blue cube (0.17 mean abs
# error on it); fine-tuned from the zoo's cube-only locator (lr 0.01, and 0.001 as its own
# fine-tuning did) its first epochs undid what it knew (0.21 on the cube) without learning
# other objects (validation 0.063 after 2 epochs). A 3x3-conv network with global pooling
# sees what is in the image, hardly where: the cube's position shows in its size and shape in
# the cortex, an arbitrary object's does not; the coordinates put "where" back.
# Test data is collected apart, from objects, tables and seeds never trained on. Every stage
# resumes where it stopped.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/anyobject_common.sh
mkdir -p $R
[ -f $R/retina.h5 ] || $RK retina build --nodes 8000 --seed 0 --width 320 --height 200 --out $R/retina.h5
DR="--randomise objects,colours,table,light,camera"
$RK collect --n 30000 --seed 10 $C $DR --out $R/random_cortical.h5 --resume
$RK collect --n 15000 --seed 11 $C $DR --policy $A --policy-fraction 1 \
    --out $R/guided_cortical.h5 --resume
# Test sets (never trained on): unseen random_urdfs on the default table in their own colours;
# the same with random colours and light on the unseen test tables; the paper's blue cube;
# duck and teddy.
$RK collect --n 2000 --seed 30 $C --object random-test --out $R/test_random_test.h5 --resume
$RK collect --n 2000 --seed 31 $C --object random-test --randomise colours,light,camera \
    --table test --out $R/test_random_test_tables.h5 --resume
$RK collect --n 2000 --seed 32 $C --object cube --out $R/test_cube.h5 --resume
$RK collect --n 2000 --seed 33 $C --object mesh-objects --out $R/test_mesh_objects.h5 --resume
[ -f $R/anyobject_cortical.h5 ] || $RK merge $R/random_cortical.h5 $R/guided_cortical.h5 \
    --out $R/anyobject_cortical.h5
$RK train-vision $R/anyobject_cortical.h5 --arch resnet64_coord --epochs 30 --lr-patience 4 \
    --precision bf16 --seed 0 --out $R/resnet64c_anyobject.h5 --resume
# More data where the agent looks, as the cube run did: 20,000 more randomised images of
# episodes guided by the dynamics agent, with more noise on its actions (0.1: views a few pixels
# to ~20 px from the centre, where an imperfect locator leaves the agent), merged with the first
# 45,000 (whose held-out rows stay held out), and the model fine-tuned on all of it at lr 0.001.
$RK collect --n 20000 --seed 12 $C $DR --policy $A --policy-fraction 1 --policy-noise 0.1 \
    --out $R/guided2_cortical.h5 --resume
[ -f $R/anyobject2_cortical.h5 ] || $RK merge $R/anyobject_cortical.h5 $R/guided2_cortical.h5 \
    --out $R/anyobject2_cortical.h5
$RK train-vision $R/anyobject2_cortical.h5 --arch resnet64_coord \
    --init-from $R/resnet64c_anyobject.h5 --epochs 10 --lr 0.001 --lr-patience 3 --precision bf16 --seed 0 \
    --out $R/resnet64c_anyobject2.h5 --resume
# Held-out errors of both locators on the test sets (and of the any-object one on its own
# held-out split), then the generalisation benchmark (results_anyobject_eval.sh) for the
# oracle, the cube-only zoo locator and this one; evaluations go to results/anyobject/.
V=results/anyobject/vision
mkdir -p $V
CUBE=model_cards/resnet64_retina/resnet64_retina.h5
[ -f $V/anyobject_heldout.h5 ] || $RK evaluate $R/resnet64c_anyobject2.h5 \
    --data $R/anyobject2_cortical.h5 --out $V/anyobject_heldout.h5 --figures $R/figures/resnet64c_anyobject2
for t in test_random_test test_random_test_tables test_cube test_mesh_objects; do
    [ -f $V/anyobject_$t.h5 ] || $RK evaluate $R/resnet64c_anyobject2.h5 --data $R/$t.h5 \
        --out $V/anyobject_$t.h5
    [ -f $V/cube_only_$t.h5 ] || $RK evaluate $CUBE --data $R/$t.h5 --out $V/cube_only_$t.h5
done
scripts/results_anyobject_eval.sh oracle
scripts/results_anyobject_eval.sh cube_only $CUBE
scripts/results_anyobject_eval.sh anyobject $R/resnet64c_anyobject2.h5
.venv/bin/python scripts/results_anyobject_histories.py
# The zoo entry (its card from these evaluations), then the tables into RESULTS.md.
E=results/anyobject
$RK zoo add resnet64_retina_anyobject $R/resnet64c_anyobject2.h5 -e $V/anyobject_test_random_test.h5 \
    -e $V/anyobject_heldout.h5 -e $E/anyobject/objects.h5 -e $E/anyobject/tables.h5 \
    --description "ResNet64-coord on 8k-retina cortical images (320x200 camera, cortex x 0.35), \
domain-randomised: objects, colours, tables, light, camera height; 65,000 random + guided images"
.venv/bin/python scripts/results_anyobject_tables.py --write
