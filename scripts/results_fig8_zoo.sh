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
# The agent on the zoo's earlier ResNet128 (fp32, without --precise-bn), not the one on today's:
# two of that run's three seeds fell apart in their last 10k steps, and its primary seed's final
# agent centres no episode (RESULTS.md, Fig. 8), where this one centres most.
add ddpg_resnet128_features features_resnet128_fp32 "DDPG on the 128-d features of the zoo's \
earlier resnet128_retina (fp32, trained without --precise-bn; the network is carried inside this \
file) + (x, y), 100k steps (Fig. 8; seeds 0, 1, 2, Table V of seed 0)"
