#!/usr/bin/env bash
# Results, any object, second round: the locator of results_anyobject.sh failed on table
# textures it had never seen (RESULTS.md, "Any object"): 16 shipped training textures were too
# few. Here every randomised episode's table top is drawn from the `procedural` set instead: the
# default wood (a quarter), a flat colour (a quarter), or a texture generated for that episode
# from a training family and a fresh seed (half; terrazzo, the test-only family, never; no seed
# of a shipped texture). The same mix of random and agent-guided episodes as the first round
# (30,000 + 15,000 + 20,000 with more action noise), new seeds, 320x200 through the same 8k
# retina; merged with the first round's 65,000 (whose held-out rows stay held out) and the
# first round's model fine-tuned on all of it. Then the same evaluations, into
# results/anyobject/anyobject_procedural/. Every stage resumes where it stopped.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/anyobject_common.sh
[ -f $R/retina.h5 ] || { echo "run scripts/results_anyobject.sh first (its retina, data, model)"; exit 1; }
DR="--randomise objects,colours,table,light,camera --table procedural"
$RK collect --n 30000 --seed 20 $C $DR --out $R/proc_random_cortical.h5 --resume
$RK collect --n 15000 --seed 21 $C $DR --policy $A --policy-fraction 1 \
    --out $R/proc_guided_cortical.h5 --resume
$RK collect --n 20000 --seed 22 $C $DR --policy $A --policy-fraction 1 --policy-noise 0.1 \
    --out $R/proc_guided2_cortical.h5 --resume
[ -f $R/anyobject3_cortical.h5 ] || $RK merge $R/anyobject2_cortical.h5 $R/proc_random_cortical.h5 \
    $R/proc_guided_cortical.h5 $R/proc_guided2_cortical.h5 --out $R/anyobject3_cortical.h5
$RK train-vision $R/anyobject3_cortical.h5 --arch resnet64_coord \
    --init-from $R/resnet64c_anyobject2.h5 --epochs 8 --lr 0.01 --lr-patience 2 --precision bf16 \
    --cache-max-mb 2048 \
    --seed 0 --out $R/resnet64c_anyobject3.h5 --resume
V=results/anyobject/vision
scripts/results_anyobject_vision.sh anyobject_procedural $R/resnet64c_anyobject3.h5 \
    $R/anyobject3_cortical.h5
scripts/results_anyobject_eval.sh anyobject_procedural $R/resnet64c_anyobject3.h5
# Trained at lr 0.01 throughout (no plateau in 8 epochs), the model above is biased near the
# image centre by ~(-0.026, +0.028), so the agent stops beside the target (RESULTS.md): two more
# epochs at lr 0.001 from it, then the same evaluations.
$RK train-vision $R/anyobject3_cortical.h5 --arch resnet64_coord \
    --init-from $R/resnet64c_anyobject3.h5 --epochs 2 --lr 0.001 --lr-patience 2 --precision bf16 \
    --cache-max-mb 2048 --seed 0 --out $R/resnet64c_anyobject4.h5 --resume
scripts/results_anyobject_vision.sh anyobject_procedural_ft $R/resnet64c_anyobject4.h5 \
    $R/anyobject3_cortical.h5
scripts/results_anyobject_eval.sh anyobject_procedural_ft $R/resnet64c_anyobject4.h5
# Better than the first round on every unseen-object row and on unseen tables: the zoo's
# any-object locator from now on.
E=results/anyobject
$RK zoo add resnet64_retina_anyobject $R/resnet64c_anyobject4.h5 \
    -e $V/anyobject_procedural_ft_test_random_test.h5 -e $V/anyobject_procedural_ft_heldout.h5 \
    -e $E/anyobject_procedural_ft/objects.h5 -e $E/anyobject_procedural_ft/tables.h5 \
    --description "ResNet64-coord on 8k-retina cortical images (320x200 camera, cortex x 0.35), \
domain-randomised: objects, colours, tables (generated per episode), light, camera height; \
130,000 random + guided images"
