#!/usr/bin/env bash
# Results, the zoo's resnet128_retina (Fig. 8's ResNet128), trained as the zoo's ResNet64 was.
# The first round's ResNet128 saw 2,400 training images for 10 epochs, so Fig. 8's first
# ResNet128 row compared an untrained network with a trained one. Here the cube data of the zoo
# ResNet64's recipe is made again (320x200 through the 8k retina of the zoo's test set, cortex
# x 0.35): 12,500 random-exploration images (seed 2) and 15,000 from episodes guided by the
# zoo's dynamics agent (seeds 3 and 4, action + noise 0.05), merged; ResNet128 is trained on
# them (EPOCHS epochs, lr ÷ 10 after PATIENCE without progress, PRECISION) and put into the zoo;
# scripts/results_zoo.sh then tests it on the zoo's fresh test set (Fig. 4's measure) and runs
# it as the agent's locator (Table V), and the card is written with those evaluations. Data and
# model go to runs/results/cube/. Every stage resumes where it stopped: rerun after a kill.
#   scripts/results_resnet128.sh              (the zoo's model: fp32, batch norm's statistics
#                                              re-estimated from 100 training batches before
#                                              each validation (train-vision --precise-bn), 35
#                                              epochs: at lr 0.001 from epoch 19, it still
#                                              improved now and then when it stopped, so it
#                                              never reached MIN_LR's plateau)
#   WORKERS=1 scripts/results_resnet128.sh    (collect in one process, beside another job)
# The earlier runs on the same data, without --precise-bn (none of them in the zoo now):
#   PRECISE_BN=0 MIN_LR=0 EPOCHS=20 MODEL=runs/results/cube/resnet128_retina_fp32.h5 ZOO=0 \
#       scripts/results_resnet128.sh          (the zoo's earlier model, results/resnet128/fp32_*:
#                                              20 epochs, batch norm's running averages)
#   PRECISE_BN=0 MIN_LR=1e-5 EPOCHS=60 ZOO=0 OUT=results/resnet128_converged \
#       MODEL=runs/results/cube/resnet128_retina_fp32_converged.h5 scripts/results_resnet128.sh
#                                             (a copy of that model trained on until it had
#                                              converged: --resume goes on from its epoch 20)
#   PRECISE_BN=0 MIN_LR=0 EPOCHS=30 PRECISION=bf16 MODEL=runs/results/cube/resnet128_bf16.h5 \
#       OUT=results/resnet128 ZOO=0 scripts/results_resnet128.sh
#                                             (results/resnet128/: 30 epochs in bf16 on a CPU
#                                              with bf16 units, evaluated there)
# Once the zoo's model changes, delete results/zoo/*_resnet128_retina.h5 so that
# results_zoo.sh evaluates the new one.
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
A=model_cards/ddpg_dynamics/ddpg_dynamics.h5
R=runs/results/cube
MODEL=${MODEL:-$R/resnet128_precise_bn.h5}
EPOCHS=${EPOCHS:-35}
PATIENCE=${PATIENCE:-3}
MIN_LR=${MIN_LR:-1e-4}  # 0: every epoch; e.g. 1e-5: until the plateau after lr reached 1e-5
PRECISION=${PRECISION:-fp32}
PRECISE_BN=${PRECISE_BN:-100}  # train-vision --precise-bn (0: off, as the earlier runs)
OUT=${OUT:-}  # a folder: evaluate the model there too (e.g. a run that stays out of the zoo)
WORKERS=${WORKERS:-2}
THREADS=${THREADS:-0}
export OMP_WAIT_POLICY=PASSIVE
mkdir -p $R
[ -f runs/results/zoo/retina.h5 ] || $RK retina build --nodes 8000 --seed 0 --width 320 \
    --height 200 --out runs/results/zoo/retina.h5
C="--width 320 --height 200 --workers $WORKERS --retina runs/results/zoo/retina.h5 --scale 0.35"
[ -f $R/random.h5 ] || $RK collect --n 12500 --seed 2 $C --out $R/random.h5 --resume
[ -f $R/guided.h5 ] || $RK collect --n 5000 --seed 3 $C --policy $A --policy-fraction 1 \
    --out $R/guided.h5 --resume
[ -f $R/guided2.h5 ] || $RK collect --n 10000 --seed 4 $C --policy $A --policy-fraction 1 \
    --out $R/guided2.h5 --resume
[ -f $R/cube_cortical.h5 ] || $RK merge $R/random.h5 $R/guided.h5 $R/guided2.h5 \
    --out $R/cube_cortical.h5
$RK train-vision $R/cube_cortical.h5 --arch resnet128 --epochs $EPOCHS --lr-patience $PATIENCE \
    --min-lr $MIN_LR --precision $PRECISION --precise-bn $PRECISE_BN --seed 0 --num-threads $THREADS --out $MODEL --resume
if [ -n "$OUT" ]; then
    mkdir -p $OUT
    [ -f $OUT/vision_test.h5 ] || $RK evaluate $MODEL --data runs/results/zoo/test_cortical.h5 \
        --num-threads $THREADS --out $OUT/vision_test.h5
    [ -f $OUT/tablev.h5 ] || $RK evaluate $A --locator vision --vision $MODEL --width 320 \
        --height 200 --episodes 100 --steps 5 --num-threads $THREADS --out $OUT/tablev.h5
fi
if [ "${ZOO:-1}" = 1 ]; then
    BN=""
    [ "$PRECISE_BN" = 0 ] || BN=", batch norm re-estimated from $PRECISE_BN batches before each \
validation (--precise-bn)"
    DESCRIPTION="ResNet128 (Table II) on the blue-cube data of the zoo's resnet64_retina \
(random-exploration and agent-guided images, 320x200, 8k retina), $PRECISION$BN \
(scripts/results_resnet128.sh)"
    $RK zoo add resnet128_retina $MODEL --description "$DESCRIPTION"
    scripts/results_zoo.sh  # evaluates the zoo's models where their evaluations are missing
    $RK zoo add resnet128_retina $MODEL -e results/zoo/vision_resnet128_retina.h5 \
        -e results/zoo/tablev_resnet128_retina.h5 --description "$DESCRIPTION"
fi
