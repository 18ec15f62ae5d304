#!/usr/bin/env bash
# Tracking a moving object (issue "Tracking a moving object in closed loop"): the zoo's 100k
# dynamics agent follows a blue cube on a 5 cm radius circle at 1, 2, 5 and 10 cm/s, 320x200
# camera, 3 episodes x 200 steps per row (the same seeds in every row), with
#   - the oracle and the cube-only zoo locator (resnet64_retina, 8k retina), the loop held at
#     25 Hz (--rate 25: 40 ms of world time per step, and the loop really runs at 25 Hz);
#   - the same with the world time of the paper's ~1 Hz loop (--dt 1: the cube moves 1 s worth
#     between two looks; run as fast as it can);
#   - the any-object zoo locator (resnet64_retina_anyobject, which carries its retina) at 5 cm/s
#     on unseen random-test objects, with one camera and with two (--stereo 0.075), with the
#     cube-only locator and the oracle beside it;
# and the loop benchmark. Writes evaluation artifacts into results/tracking/ (shipped, small;
# RESULTS.md's tables are printed from them by scripts/results_tracking_tables.py). Reruns skip
# finished files.
set -euo pipefail
cd "$(dirname "$0")/.."
RK=${RK:-.venv/bin/retinakit}
A=model_cards/ddpg_dynamics/ddpg_dynamics.h5
V=model_cards/resnet64_retina/resnet64_retina.h5
ANY=model_cards/resnet64_retina_anyobject/resnet64_retina_anyobject.h5
OUT=results/tracking
mkdir -p "$OUT"
E="--width 320 --height 200 --episodes 3 --steps 200"
run() {  # run OUT_FILE ARGS...: one tracking run, unless its artifact exists
    local out=$OUT/$1; shift
    [ -f "$out" ] || $RK track $A $E "$@" --out "$out"
}
# A static cube first: the agent's own centring error, the floor under every tracking error.
run oracle_static.h5 --locator oracle --motion static --rate 25
run cube_only_static.h5 --locator vision --vision $V --motion static --rate 25
for cm in 1 2 5 10; do
    speed=$(printf '0.%02d' "$cm")
    C="--motion circle --speed $speed"
    run "oracle_${cm}cm.h5" --locator oracle $C --rate 25
    run "cube_only_${cm}cm.h5" --locator vision --vision $V $C --rate 25
    run "oracle_${cm}cm_1hz.h5" --locator oracle $C --dt 1
    run "cube_only_${cm}cm_1hz.h5" --locator vision --vision $V $C --dt 1
done
# As fast as it can (world time 40 ms per step), with a video of the first episode.
run cube_only_5cm_fast.h5 --locator vision --vision $V --motion circle --speed 0.05 \
    --video $OUT/cube_only_5cm.mp4
C="--motion circle --speed 0.05 --rate 25 --object random-test"
run oracle_random_test_5cm.h5 --locator oracle $C
run cube_only_random_test_5cm.h5 --locator vision --vision $V $C
run anyobject_random_test_5cm.h5 --locator vision --vision $ANY $C
# ... and with a second wrist camera (evaluate/track --stereo: the table smoothed flat around
# what stands up from it; one more render per frame)
run anyobject_stereo_random_test_5cm.h5 --locator vision --vision $ANY --stereo 0.075 $C
[ -f $OUT/bench_loop.json ] || $RK bench loop --steps 60 --json $OUT/bench_loop.json
