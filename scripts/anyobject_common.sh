# Sourced by the any-object scripts (results_anyobject*.sh): the tool, the runs folder, the zoo's
# dynamics agent that guides collection and is evaluated, and the capture every round used:
# 320x200 camera through the 8k retina of results_anyobject.sh, cortex x 0.35.
RK=.venv/bin/retinakit
R=runs/results/anyobject
A=model_cards/ddpg_dynamics/ddpg_dynamics.h5
C="--width 320 --height 200 --workers 2 --retina $R/retina.h5 --scale 0.35"
export OMP_WAIT_POLICY=PASSIVE
