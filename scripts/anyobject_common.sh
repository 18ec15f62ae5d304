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
