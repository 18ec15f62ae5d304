#!/usr/bin/env bash
# Results, Fig. 8's ResNet128 trained as the zoo's ResNet64 was. The zoo's resnet128_retina is
# the first round's (2,400 training images, 10 epochs; validation MSE 0.035 against ResNet64's
# 0.00035), so Fig. 8's ResNet128 row compared an untrained network with a trained one. Here the
# cube data of the zoo ResNet64's recipe is made again (320x200 through the 8k retina of the
# zoo's test set, cortex x 0.35): 12,500 random-exploration images (seed 2) and 15,000 from
# episodes guided by the zoo's dynamics agent (seeds 3 and 4, action + noise 0.05), merged;
# ResNet128 is trained on them (30 epochs, lr ÷ 10 after 3 without progress, bf16), tested on
# the zoo's fresh test set (Fig. 4's measure) and run as the agent's locator (Table V). Into
# runs/results/cube/ (data, model) and results/resnet128/ (evaluations, shipped). Every stage
# resumes where it stopped: rerun the script after a kill.
#   WORKERS=1 scripts/results_resnet128.sh     (collect in one process, beside another job)
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
A=model_cards/ddpg_dynamics/ddpg_dynamics.h5
R=runs/results/cube
OUT=results/resnet128
WORKERS=${WORKERS:-2}
THREADS=${THREADS:-0}
export OMP_WAIT_POLICY=PASSIVE
mkdir -p $R $OUT
C="--width 320 --height 200 --workers $WORKERS --retina runs/results/zoo/retina.h5 --scale 0.35"
[ -f $R/random.h5 ] || $RK collect --n 12500 --seed 2 $C --out $R/random.h5 --resume
[ -f $R/guided.h5 ] || $RK collect --n 5000 --seed 3 $C --policy $A --policy-fraction 1 \
    --out $R/guided.h5 --resume
[ -f $R/guided2.h5 ] || $RK collect --n 10000 --seed 4 $C --policy $A --policy-fraction 1 \
    --out $R/guided2.h5 --resume
[ -f $R/cube_cortical.h5 ] || $RK merge $R/random.h5 $R/guided.h5 $R/guided2.h5 \
    --out $R/cube_cortical.h5
$RK train-vision $R/cube_cortical.h5 --arch resnet128 --epochs 30 --lr-patience 3 \
    --precision bf16 --seed 0 --num-threads $THREADS --out $R/resnet128_retina.h5 --resume
[ -f $OUT/vision_test.h5 ] || $RK evaluate $R/resnet128_retina.h5 \
    --data runs/results/zoo/test_cortical.h5 --num-threads $THREADS --out $OUT/vision_test.h5
[ -f $OUT/tablev.h5 ] || $RK evaluate $A --locator vision --vision $R/resnet128_retina.h5 \
    --width 320 --height 200 --episodes 100 --steps 5 --num-threads $THREADS --out $OUT/tablev.h5
