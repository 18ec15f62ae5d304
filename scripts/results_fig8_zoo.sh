#!/usr/bin/env bash
# Zoo entries of the Fig. 8 feature agents (issue #14), for each run scripts/results_fig8.sh has
# finished (agent and Table V evaluation both there): ddpg_resnet64_features (replacing the old
# 4k-step one) and ddpg_resnet128_features. A features agent carries its ResNet, so each entry
# runs from its own file. Reruns regenerate the cards.
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
R=${R:-runs/results/fig8}
OUT=${OUT:-results/fig8}
add() {  # add ZOO_NAME RUN_NAME DESCRIPTION
    local agent=$R/$2.h5 eval=$OUT/tablev_$2.h5
    if [ -f "$agent" ] && [ -f "$eval" ]; then
        $RK zoo add "$1" "$agent" -e "$eval" --description "$3"
    else
        echo "$1: $2 not finished yet (scripts/results_fig8.sh), skipped"
    fi
}
add ddpg_resnet64_features features_resnet64_retina "DDPG on the 64-d features of the zoo's \
resnet64_retina + (x, y), 100k steps (Fig. 8; seeds 0, 1, 2, Table V of seed 0)"
add ddpg_resnet128_features features_resnet128_retina "DDPG on the 128-d features of the zoo's \
resnet128_retina + (x, y), 100k steps (Fig. 8; seeds 0, 1, 2, Table V of seed 0)"
