#!/usr/bin/env bash
# Results, any object, third round: the same 130,000 randomised images as round 2
# (results_anyobject_procedural.sh), the same convolutions (round 2's final model), a new head.
# Round 2's pooled regression head centred almost nothing on unseen table textures: on their
# images its error was ~0.14, on textured tables of its own training families ~0.15. The
# soft-argmax head (`resnet64_coord_spatial`, vision/models.py) scores every conv3 cell and reads
# (u, v) off the retina's geometry. Fine-tuned from round 2 (its split, its held-out rows), then
# the same evaluations into results/anyobject/anyobject_spatial/ and results/anyobject/vision/.
# Then two epochs at lr 0.001 (anyobject_spatial_ft), then offset votes (anyobject_votes),
# each with the same evaluations. Every stage
# resumes where it stopped.
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
R=runs/results/anyobject
V=results/anyobject/vision
EPOCHS=${EPOCHS:-5}
export OMP_WAIT_POLICY=PASSIVE
[ -f $R/resnet64c_anyobject4.h5 ] || { echo "run scripts/results_anyobject_procedural.sh first"; exit 1; }
$RK train-vision $R/anyobject3_cortical.h5 --arch resnet64_coord_spatial \
    --init-from $R/resnet64c_anyobject4.h5 --epochs "$EPOCHS" --lr 0.01 --lr-patience 0 \
    --precision bf16 --cache-max-mb 2048 --seed 0 --out $R/resnet64cs_anyobject.h5 --resume
for t in test_random_test test_random_test_tables test_cube test_mesh_objects; do
    [ -f $V/anyobject_spatial_$t.h5 ] || $RK evaluate $R/resnet64cs_anyobject.h5 \
        --data $R/$t.h5 --out $V/anyobject_spatial_$t.h5
done
[ -f $V/anyobject_spatial_heldout.h5 ] || $RK evaluate $R/resnet64cs_anyobject.h5 \
    --data $R/anyobject3_cortical.h5 --out $V/anyobject_spatial_heldout.h5
scripts/results_anyobject_eval.sh anyobject_spatial $R/resnet64cs_anyobject.h5
# Two epochs at lr 0.001 (as round 2: the low rate takes off the last bias near the centre).
$RK train-vision $R/anyobject3_cortical.h5 --arch resnet64_coord_spatial \
    --init-from $R/resnet64cs_anyobject.h5 --epochs 2 --lr 0.001 --lr-patience 2 \
    --precision bf16 --cache-max-mb 2048 --seed 0 --out $R/resnet64cs_anyobject2.h5 --resume
for t in test_random_test test_random_test_tables test_cube test_mesh_objects; do
    [ -f $V/anyobject_spatial_ft_$t.h5 ] || $RK evaluate $R/resnet64cs_anyobject2.h5 \
        --data $R/$t.h5 --out $V/anyobject_spatial_ft_$t.h5
done
[ -f $V/anyobject_spatial_ft_heldout.h5 ] || $RK evaluate $R/resnet64cs_anyobject2.h5 \
    --data $R/anyobject3_cortical.h5 --out $V/anyobject_spatial_ft_heldout.h5
scripts/results_anyobject_eval.sh anyobject_spatial_ft $R/resnet64cs_anyobject2.h5
# Offset votes (resnet64_coord_spatial_offset): every cell also says how far the object's
# bounding-box centre is from it; fine-tuned from the step above (its soft-argmax kept, the
# votes from zero), 2 epochs at lr 0.002, the same evaluations (anyobject_votes).
$RK train-vision $R/anyobject3_cortical.h5 --arch resnet64_coord_spatial_offset \
    --init-from $R/resnet64cs_anyobject2.h5 --epochs 2 --lr 0.002 --lr-patience 2 \
    --precision bf16 --cache-max-mb 2048 --seed 0 --out $R/resnet64cso_anyobject.h5 --resume
for t in test_random_test test_random_test_tables test_cube test_mesh_objects; do
    [ -f $V/anyobject_votes_$t.h5 ] || $RK evaluate $R/resnet64cso_anyobject.h5 \
        --data $R/$t.h5 --out $V/anyobject_votes_$t.h5
done
[ -f $V/anyobject_votes_heldout.h5 ] || $RK evaluate $R/resnet64cso_anyobject.h5 \
    --data $R/anyobject3_cortical.h5 --out $V/anyobject_votes_heldout.h5
scripts/results_anyobject_eval.sh anyobject_votes $R/resnet64cso_anyobject.h5
