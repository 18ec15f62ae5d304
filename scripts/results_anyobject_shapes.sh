#!/usr/bin/env bash
# Any object, awkward shapes (issue #58 item 5): the zoo's any-object locator fine-tuned to the
# `core` label (docs/concepts/object-centre.md) on new data, then the per-family benchmark.
#   scripts/results_anyobject_shapes.sh [data|train|eval]   (default: all three, in order)
# Training data: primitives, random-train and awkward-train (ell, tee, arm), one entry a third
# of the episodes, every factor randomised, tables generated per episode; half the episodes
# guided by the zoo's dynamics agent (policy noise 0.1), labelled with --label-centre core.
# Held back from training (the benchmark's test families): random-test, duck, teddy, the
# procedural mugs (handle) and U-shapes (ushape), and pybullet_data's objects/mug.urdf; no
# pybullet_data model with a handle is trained on. Every stage resumes where it stopped.
set -euo pipefail
cd "$(dirname "$0")/.."
RK=${RK:-.venv/bin/retinakit}
R=${R:-runs/shapes}
N=${N:-10000}
EPOCHS=${EPOCHS:-2}
EPISODES=${EPISODES:-40}
A=model_cards/ddpg_dynamics/ddpg_dynamics.h5
Z=model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5
export OMP_NUM_THREADS=1 OMP_WAIT_POLICY=PASSIVE
mkdir -p "$R"
stage=${1:-all}
if [ "$stage" = all ] || [ "$stage" = data ]; then
    [ -f $R/retina.h5 ] || $RK retina build --nodes 8000 --seed 0 --width 320 --height 200 \
        --out $R/retina.h5
    # two halves (seeds 5800, 5801) that can run side by side, merged
    for part in 0 1; do
        $RK collect --n $((N / 2)) --seed $((5800 + part)) --width 320 --height 200 \
            --retina $R/retina.h5 --scale 0.35 --object primitives,random-train,awkward-train \
            --label-centre core --randomise objects,colours,table,light,camera \
            --table procedural --policy $A --policy-fraction 0.5 --policy-noise 0.1 \
            --out $R/shapes${part}_cortical.h5 --resume &
        [ -n "${PARALLEL:-}" ] || wait
    done
    wait
    [ -f $R/shapes_cortical.h5 ] || $RK merge $R/shapes0_cortical.h5 $R/shapes1_cortical.h5 \
        --out $R/shapes_cortical.h5
fi
if [ "$stage" = all ] || [ "$stage" = train ]; then
    # The measured model (docs/concepts/object-centre.md) was trained on the first half alone
    # (the second was stopped for time); TRAIN_DATA=$R/shapes_cortical.h5 trains on both.
    $RK train-vision "${TRAIN_DATA:-$R/shapes0_cortical.h5}" --arch resnet64_coord_spatial_offset --init-from $Z \
        --epochs "$EPOCHS" --lr 0.002 --lr-patience 2 --precision bf16 --num-threads 1 \
        --cache-max-mb 2048 --seed 0 --checkpoint-minutes 5 --no-tensorboard \
        --out $R/resnet64cso_anyobject_core.h5 --resume
fi
if [ "$stage" = all ] || [ "$stage" = eval ]; then
    # The benchmark: the zoo's dynamics agent on each model's (u, v), 25 fixations, the same
    # episode seeds in every group; by_family in each artifact's metrics. Two artifacts per
    # model (the trained-on kinds, and the awkward ones), which can run side by side;
    # scripts/results_anyobject_shapes_tables.py pools them by family.
    PARTS="a:cube,primitives,random-test,duck,teddy b:awkward-train,handle,ushape,objects/mug.urdf"
    E="--locator vision --fixations 25 --width 320 --height 200 --episodes $EPISODES --steps 5"
    # The fine-tuned model on its label, the zoo's model on the label it was trained on (box),
    # then the zoo's model judged by the new label (what the label alone changes).
    for m in ${MODELS:-core:$R/resnet64cso_anyobject_core.h5:core zoo_box:$Z:box zoo_core:$Z:core}; do
        IFS=: read -r name model label <<< "$m"
        for g in $PARTS; do
            $RK evaluate $A $E --vision "$model" --object "${g#*:}" --label-centre "$label" \
                --out "$R/eval_${name}_${g%%:*}.h5" --resume &
            [ -n "${PARALLEL:-}" ] || wait
        done
        wait
    done
fi
