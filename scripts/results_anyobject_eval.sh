#!/usr/bin/env bash
# The generalisation benchmark of one locator (issue "Any object"), 100 episodes x 5 steps per
# row with the zoo's 100k dynamics agent, 320x200 camera, the same episode seeds in every row:
#   scripts/results_anyobject_eval.sh NAME VISION.h5 [LOCATOR OPTIONS...]   (NAME=oracle: no
#   vision model; options such as --fixations 9 go to every evaluate)
# Writes evaluation artifacts into results/anyobject/NAME/ (shipped; the tables in RESULTS.md
# are printed from them by scripts/results_anyobject_tables.py). Reruns skip finished files.
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
A=model_cards/ddpg_dynamics/ddpg_dynamics.h5
NAME=$1
OUT=results/anyobject/$NAME
mkdir -p "$OUT"
if [ "$NAME" = oracle ]; then L="--locator oracle"; else L="--locator vision --vision $2 ${*:3}"; fi
E="$L --width 320 --height 200 --episodes 100 --steps 5"
run() {  # run OUT_FILE ARGS...: one evaluation, unless its artifact exists
    local out=$OUT/$1; shift
    [ -f "$out" ] || $RK evaluate $A $E "$@" --out "$out"
}
OBJECTS="--object cube,primitives,random-train,random-test,duck,teddy"
[ "$NAME" = oracle ] && { run objects.h5 $OBJECTS; exit 0; }
# Tables never trained on (the shipped test textures, one family never seen): first, as the
# hardest test so far.
run tables.h5 --object cube,random-test --table test
# Shapes trained on (primitives, random-train) or not (random-test, duck, teddy), the paper's
# cube; each in its own colours on the default table.
run objects.h5 $OBJECTS
# Cubes of other colours.
for c in red:1,0,0 green:0,1,0 yellow:1,1,0 white:1,1,1 black:0.1,0.1,0.1; do
    run "cube_${c%%:*}.h5" --object cube --colour "${c#*:}"
done
# Two objects in view (the second is red): where does the view centre end up?
run two_cubes.h5 --object cube --second-object cube
run two_objects.h5 --object random-test --second-object random-test
