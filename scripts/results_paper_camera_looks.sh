#!/usr/bin/env bash
# Results, the paper's camera (issue #18): a camera's retina and downscale networks
# (results_paper_camera.sh) looking at every frame from a grid of fixations (`evaluate
# --fixations`, retinakit/vision/fixations.py: the frame shifted by whole pixels, each look's
# (u, v) moved back, the looks averaged) instead of one. CAMERA=1280x800 (default): the round-2
# networks, the retina's being the zoo's resnet64_retina50k; CAMERA=320x200: the round-1 pair,
# from their carried files (kept there until that camera's round 2 is evaluated; then from git:
# the commits that carried them).
#   1. the grids: 9 or 25 looks, SACCADES apart (fractions of the image height: the same scene
#      distances at both cameras), and the single look, each with the retina's network steering
#      the zoo's agent on EPISODES episodes of their own seeds (TUNE_SEED on: not Table V's),
#      into results/paper_camera/CAMERA/fixations/;
#   2. the grid with the best episode reward there (fewer looks on a tie), on Table V's own
#      episodes, with the retina's network and, where DOWNSCALE names its file (a default at
#      320x200), the downscale's: results/paper_camera/CAMERA/tablev_{kind}_looks.h5; and, a
#      second sample of new episodes, that grid and the single look on 100 episodes from
#      SECOND_SEED on, the retina's network;
#   3. at 1280x800, the zoo entry's card regenerated with that evaluation (once), its
#      description naming the grid.
# Every evaluation is skipped where its file exists: rerun after a kill.
#   scripts/results_paper_camera_looks.sh
#   DOWNSCALE=path/to/resnet64_downscale_more.h5 scripts/results_paper_camera_looks.sh
#   CAMERA=320x200 scripts/results_paper_camera_looks.sh
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
A=model_cards/ddpg_dynamics/ddpg_dynamics.h5
CAMERA=${CAMERA:-1280x800}
case $CAMERA in
    1280x800) W=1280 H=800 KIND=cortical_more
        RETINA=model_cards/resnet64_retina50k/resnet64_retina50k.h5
        DOWNSCALE=${DOWNSCALE:-} ;;
    320x200) W=320 H=200 KIND=cortical
        RETINA=results/paper_camera/carried/320x200_resnet64_cortical.h5
        DOWNSCALE=${DOWNSCALE:-results/paper_camera/carried/320x200_resnet64_downscale.h5} ;;
    *) echo "CAMERA: no camera $CAMERA (1280x800, 320x200)" >&2; exit 2 ;;
esac
OUT=${OUT:-results/paper_camera}/$CAMERA
TUNE=$OUT/fixations
EPISODES=${EPISODES:-50}
TUNE_SEED=${TUNE_SEED:-5000000}
SECOND_SEED=${SECOND_SEED:-7000000}
SACCADES=${SACCADES:-0.00625 0.0125 0.025 0.05}
THREADS=${THREADS:-0}
mkdir -p $TUNE

steer() {  # steer OUT VISION [evaluate options]: the zoo agent at CAMERA on VISION's (u, v)
    local out=$1 vision=$2; shift 2
    [ -f $out ] || $RK evaluate $A --locator vision --vision $vision --width $W --height $H \
        --steps 5 --num-threads $THREADS --out $out "$@"
}

steer $TUNE/tablev_${KIND}_f1_centre.h5 $RETINA --episodes $EPISODES --seed $TUNE_SEED
for looks in 9 25; do
    for s in $SACCADES; do
        steer $TUNE/tablev_${KIND}_f${looks}_s${s#0.}.h5 $RETINA --episodes $EPISODES \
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
echo "$CAMERA, best grid on episodes from $TUNE_SEED: $looks looks, spacing $saccade of the height"
[ "$looks" -gt 1 ] || { echo "no grid beats the single look: nothing more to run"; exit 0; }
grid="--fixations $looks --saccade $saccade"
steer $OUT/tablev_${KIND}_looks.h5 $RETINA --episodes 100 $grid
[ -z "$DOWNSCALE" ] || steer $OUT/tablev_${KIND/cortical/downscale}_looks.h5 $DOWNSCALE \
    --episodes 100 $grid
steer $TUNE/tablev_${KIND}_f1_centre_second.h5 $RETINA --episodes 100 --seed $SECOND_SEED
steer $TUNE/tablev_${KIND}_f${looks}_s${saccade#0.}_second.h5 $RETINA --episodes 100 \
    --seed $SECOND_SEED $grid

[ $CAMERA = 1280x800 ] || exit 0
# (once: a card that names the evaluation has it)
grep -qs "(tablev_cortical_more_looks.h5" model_cards/resnet64_retina50k/README.md && exit 0
$RK zoo add resnet64_retina50k $RETINA \
    -e $OUT/vision_cortical_more.h5 -e $OUT/tablev_cortical_more.h5 \
    -e $OUT/tablev_cortical_more_looks.h5 \
    --description "ResNet64 on 50k-retina cortical images (1280x800 camera, the paper's lens, \
cortex x 0.2); random + guided blue-cube images, then fine-tuned with more guided images. As a \
locator, use it with $looks looks per frame (evaluate --locator vision $grid: $looks retina \
passes and one batched forward per frame): the agent ends nearer the cube"
