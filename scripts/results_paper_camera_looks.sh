#!/usr/bin/env bash
# Results, the paper's camera (issue #18): the 1280x800 round-2 locators (results_paper_camera.sh)
# looking at every frame from a grid of fixations (`evaluate --fixations`, retinakit/vision/
# fixations.py: the frame shifted by whole pixels, each look's (u, v) moved back, the looks
# averaged) instead of one.
#   1. the grids: 9 or 25 looks, 5 to 40 px apart (SACCADES, fractions of the 800 px height),
#      and the single look, each steering the zoo's agent on EPISODES episodes of their own
#      seeds (TUNE_SEED on: not Table V's), with the zoo's resnet64_retina50k, into
#      results/paper_camera/1280x800/fixations/;
#   2. the grid with the best episode reward there (fewer looks on a tie), on Table V's own
#      episodes, for the retina's network (the zoo's) and, where DOWNSCALE names its file, the
#      downscale's: results/paper_camera/1280x800/tablev_{kind}_looks.h5; and, a second sample
#      of new episodes, that grid and the single look on 100 episodes from SECOND_SEED on;
#   3. the zoo entry's card regenerated with that evaluation (once), its description naming
#      the grid.
# Every evaluation is skipped where its file exists: rerun after a kill.
#   scripts/results_paper_camera_looks.sh
#   DOWNSCALE=path/to/resnet64_downscale_more.h5 scripts/results_paper_camera_looks.sh
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
A=model_cards/ddpg_dynamics/ddpg_dynamics.h5
ZOO_MODEL=model_cards/resnet64_retina50k/resnet64_retina50k.h5
OUT=${OUT:-results/paper_camera/1280x800}
TUNE=$OUT/fixations
EPISODES=${EPISODES:-50}
TUNE_SEED=${TUNE_SEED:-5000000}
SECOND_SEED=${SECOND_SEED:-7000000}
SACCADES=${SACCADES:-0.00625 0.0125 0.025 0.05}
THREADS=${THREADS:-0}
DOWNSCALE=${DOWNSCALE:-}
mkdir -p $TUNE

steer() {  # steer OUT VISION [evaluate options]: the zoo agent at 1280x800 on VISION's (u, v)
    local out=$1 vision=$2; shift 2
    [ -f $out ] || $RK evaluate $A --locator vision --vision $vision --width 1280 --height 800 \
        --steps 5 --num-threads $THREADS --out $out "$@"
}

steer $TUNE/tablev_cortical_more_f1_centre.h5 $ZOO_MODEL --episodes $EPISODES --seed $TUNE_SEED
for looks in 9 25; do
    for s in $SACCADES; do
        steer $TUNE/tablev_cortical_more_f${looks}_s${s#0.}.h5 $ZOO_MODEL --episodes $EPISODES \
            --seed $TUNE_SEED --fixations $looks --saccade $s
    done
done

# The best grid on those episodes: "looks saccade" (the single look wins as "1 0").
best=$(.venv/bin/python - "$TUNE" "$TUNE_SEED" "$EPISODES" <<'EOF'
import json, sys
from pathlib import Path

import h5py

runs = []
for path in Path(sys.argv[1]).glob("tablev_*.h5"):
    with h5py.File(path, "r") as fh:
        c, m = json.loads(fh.attrs["config"]), json.loads(fh.attrs["metrics"])
    if (c["seed"], c["episodes"]) == (int(sys.argv[2]), int(sys.argv[3])):  # the tuning runs
        runs.append((-m["mean_reward"], c["fixations"],
                     c["saccade"] if c["fixations"] > 1 else 0))
_, looks, saccade = min(runs)
print(looks, saccade)
EOF
)
read -r looks saccade <<< "$best"
echo "best grid on episodes from $TUNE_SEED: $looks looks, spacing $saccade of the height"
[ "$looks" -gt 1 ] || { echo "no grid beats the single look: nothing more to run"; exit 0; }
steer $OUT/tablev_cortical_more_looks.h5 $ZOO_MODEL --episodes 100 --fixations $looks \
    --saccade $saccade
[ -z "$DOWNSCALE" ] || steer $OUT/tablev_downscale_more_looks.h5 $DOWNSCALE --episodes 100 \
    --fixations $looks --saccade $saccade
steer $TUNE/tablev_cortical_more_f1_centre_seed7m.h5 $ZOO_MODEL --episodes 100 \
    --seed $SECOND_SEED
steer $TUNE/tablev_cortical_more_f${looks}_s${saccade#0.}_seed7m.h5 $ZOO_MODEL --episodes 100 \
    --seed $SECOND_SEED --fixations $looks --saccade $saccade

# (once: a card that names the evaluation has it)
grep -qs "(tablev_cortical_more_looks.h5" model_cards/resnet64_retina50k/README.md && exit 0
$RK zoo add resnet64_retina50k $ZOO_MODEL \
    -e $OUT/vision_cortical_more.h5 -e $OUT/tablev_cortical_more.h5 \
    -e $OUT/tablev_cortical_more_looks.h5 \
    --description "ResNet64 on 50k-retina cortical images (1280x800 camera, the paper's lens, \
cortex x 0.2); random + guided blue-cube images, then fine-tuned with more guided images. As a \
locator, use it with $looks looks per frame (evaluate --locator vision --fixations $looks \
--saccade $saccade: $looks retina passes and one batched forward per frame): the agent ends \
nearer the cube"
