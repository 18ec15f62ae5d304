# Sourced by the any-object scripts (results_anyobject*.sh): the tool, the runs folder, the zoo's
# dynamics agent that guides collection and is evaluated, and the capture every round used:
# 320x200 camera through the 8k retina of results_anyobject.sh, cortex x 0.35.
RK=.venv/bin/retinakit
R=runs/results/anyobject
A=model_cards/ddpg_dynamics/ddpg_dynamics.h5
C="--width 320 --height 200 --workers 2 --retina $R/retina.h5 --scale 0.35"
export OMP_WAIT_POLICY=PASSIVE

# more_table_data TABLE SEED PREFIX: 20,000 random-exploration and 20,000 agent-guided (policy
# noise 0.1) images, every factor randomised, on `--table TABLE`, with the seeds SEED and SEED+1,
# into $R/PREFIX_random_cortical.h5 and $R/PREFIX_guided_cortical.h5 (rounds 5 and 6).
more_table_data() {
    local dr="--randomise objects,colours,table,light,camera --table $1"
    $RK collect --n 20000 --seed "$2" $C $dr --out "$R/$3_random_cortical.h5" --resume
    $RK collect --n 20000 --seed $(($2 + 1)) $C $dr --policy $A --policy-fraction 1 \
        --policy-noise 0.1 --out "$R/$3_guided_cortical.h5" --resume
}

# fine_tune_votes DATA FROM OUT: the votes network (resnet64_coord_spatial_offset) FROM,
# fine-tuned on DATA for EPOCHS (2) at lr 0.002, into OUT, as an ARCH (FROM's architecture, or
# one with another head); the held-out images stay FROM's.
fine_tune_votes() {
    $RK train-vision "$1" --arch "${ARCH:-resnet64_coord_spatial_offset}" --init-from "$2" \
        --epochs "${EPOCHS:-2}" --lr 0.002 --lr-patience 2 --precision bf16 --cache-max-mb 2048 \
        --seed 0 --out "$3" --resume
}

# zoo_card: the zoo entry of resnet64_retina_anyobject (round 5's network, unchanged since), its
# card made from its image tests and the Table V evaluations of how it is used now: with 25
# fixations (round 8) and with a second camera (round 9), those present. `zoo add` writes the
# zoo's copy of the model it reads: it is given a copy of the zoo's file.
zoo_card() {
    local z=model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5
    local v=results/anyobject/vision m=$R/resnet64cso_anyobject_textured_zoo.h5 f
    local evals=(-e $v/anyobject_textured_test_random_test.h5 -e $v/anyobject_textured_heldout.h5)
    for f in results/anyobject/anyobject_stereo/{objects,tables}.h5 \
             results/anyobject/anyobject_textured_fix25/{objects,tables}.h5; do
        [ -f "$f" ] && evals+=(-e "$f")
    done
    mkdir -p $R
    cp $z $m
    $RK zoo add resnet64_retina_anyobject $m "${evals[@]}" \
        --description "ResNet64-coord with a spatial soft-argmax head and offset votes \
(resnet64_coord_spatial_offset) on 8k-retina cortical images (320x200 camera, cortex x 0.35), \
domain-randomised: objects, colours, tables (generated per episode), light, camera height; \
182,000 random + guided images, 40,000 of them on a generated texture every episode. As a \
locator, use it with 25 fixations per frame (evaluate --locator vision --fixations 25: 25 \
retina passes and one batched forward per frame; --fixations 9 costs a third), and on tables \
with object-like patterns (flecks, stripes) with a second wrist camera (--stereo 0.075: the \
table smoothed flat around what stands up from it; one more render per frame)"
}
