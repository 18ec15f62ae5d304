#!/usr/bin/env bash
# Results, Table V and generalisation: the 100k dynamics agent with each locator and object.
set -uo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
R=runs/results
A=$R/agent_dynamics.h5
E="--width 320 --height 200 --episodes 100 --steps 5"
$RK evaluate --force $A --episodes 100 --steps 5 --out $R/tablev_oracle.h5 --video $R/figures/agent_oracle_episode.png
$RK evaluate --force $A --locator threshold $E --out $R/tablev_threshold.h5
$RK evaluate --force $A --locator vision --vision $R/resnet64_retina.h5 $E --out $R/tablev_resnet64_retina.h5 --video $R/figures/agent_vision_episode.png
$RK evaluate --force $A --locator vision --vision $R/resnet64_downscale.h5 $E --out $R/tablev_resnet64_downscale.h5
$RK evaluate --force $A --locator vision --vision $R/resnet64_retina.h5 $E --object duck --out $R/gen_duck.h5
$RK evaluate --force $A --locator vision --vision $R/resnet64_retina.h5 $E --object teddy --out $R/gen_teddy.h5
$RK evaluate --force $A --locator vision --vision $R/resnet64_retina.h5 $E --second-object cube --out $R/gen_two_cubes.h5 --video $R/figures/agent_two_cubes.png
