#!/usr/bin/env bash
# Results, the paper's camera (issue #18): frames through the retina against a plain downscale of
# the same frames to the same pixel budget, ResNet64 on each by the same recipe, same episodes,
# same split; at the paper's 1280x800 with the 50k retina (the shipped tessellation, the paper's
# ~926 px lens), and beside it at 320x200 with the 8k retina.
#   - data: N_RANDOM random-exploration images and N_GUIDED from episodes guided by the zoo's
#     dynamics agent (as the cube run did), each written once by `collect --retina
#     --also-downscale` (cortical and downscaled images of the same frames; no full frames kept);
#   - ResNet64 trained on each to convergence (PRECISION; the learning rate ÷10 after PATIENCE
#     epochs without a better validation loss, until it would drop below MIN_LR, at most EPOCHS
#     epochs), evaluated on its held-out episodes (errors by eccentricity included), and
#     steering the zoo's agent (Table V, 100 episodes x 5 steps) at the camera's size;
#   - then N_MORE more guided images (the cube run's share of guided images: about half), and
#     each network fine-tuned on all of them from its converged weights (`--init-from`, from
#     FINETUNE_LR; its held-out episodes stay held out), evaluated the same way (kind
#     cortical_more / downscale_more).
# SCALE is the cortical scale of the 50k retina: 0.2 on a CPU (the runs of RESULTS.md: a 104x54
# cortical image, under twice the pixels of the 8k retina's 76x42 at 320x200, which uses 0.35
# as every 320x200 run here); the paper's 0.7 costs ~12x per image of 0.2 and wants a GPU.
# Every stage resumes where it stopped: rerun the script after a kill.
# A training's state can outlive the machine (its runs/ folder does not): stop the script
# (kill -TERM: the training saves at its next batch), then `scripts/results_paper_camera.sh carry`
# copies every unfinished training's partial file into CARRY, to commit, with each finished
# first-round network a round 2 still starts from. On a fresh machine the script collects the
# same data again (same seeds: the same contents, under new ids) and the training resumes from
# the carried file (train-vision --resume checks that it is that data; --init-from finds the
# starting network's held-out episodes in it by the same check).
#   scripts/results_paper_camera.sh
#   KINDS=cortical THREADS=1 scripts/results_paper_camera.sh > pc.log 2>&1 &
#   KINDS=downscale THREADS=1 scripts/results_paper_camera.sh > pc_downscale.log 2>&1 &
#                                                (the pair side by side, one core each)
#   CAMERAS=320x200 KINDS=downscale scripts/results_paper_camera.sh   (that camera's downscale only)
#   scripts/results_paper_camera.sh carry
#   N_RANDOM=40 N_GUIDED=20 N_MORE=20 EPOCHS=1 EPISODES=3 R=/tmp/pc OUT=/tmp/pco FIG=/tmp/pcf ZOO=0 \
#       scripts/results_paper_camera.sh          (a smoke run)
set -euo pipefail
cd "$(dirname "$0")/.."
RK=.venv/bin/retinakit
A=model_cards/ddpg_dynamics/ddpg_dynamics.h5
N_RANDOM=${N_RANDOM:-14000}
N_GUIDED=${N_GUIDED:-6000}
N_MORE=${N_MORE:-9000}  # round 2's guided images (0: no round 2)
FINETUNE_LR=${FINETUNE_LR:-0.001}
SCALE=${SCALE:-0.2}
EPOCHS=${EPOCHS:-50}  # an upper bound only: the plateau at MIN_LR ends a run (--resume takes a new one)
PATIENCE=${PATIENCE:-3}
MIN_LR=${MIN_LR:-1e-4}  # from 0.01: two drops, then the plateau at 1e-4 ends the run
# fp32 on every CPU: these trainings go on across machines (carry, below), and a resumed run
# keeps the precision it started in, as the other network of its pair must. bf16 would be ~2x
# fp32 on a CPU with AVX512-BF16 or AMX, but emulated and 5.5x slower than fp32 on an AVX2-only
# EPYC (`retinakit bench vision`), where a run started on the first could then be stuck.
PRECISION=${PRECISION:-fp32}
WORKERS=${WORKERS:-2}  # collect processes (1 leaves a core to another job)
THREADS=${THREADS:-0}  # torch threads of train-vision and evaluate (0: every core; 1 beside a job)
# The networks of each camera this run trains, in order. Two runs, KINDS=cortical and
# KINDS=downscale with THREADS=1 each, train a pair side by side (the data is made once: the
# second waits for the first's collect).
KINDS=${KINDS:-cortical downscale}
# The cameras this run goes through, in order (e.g. CAMERAS=320x200 to train its pair first).
CAMERAS=${CAMERAS:-1280x800 320x200}
for camera_name in $CAMERAS; do
    case $camera_name in 1280x800|320x200) ;;
        *) echo "CAMERAS: no camera $camera_name (1280x800, 320x200)" >&2; exit 2 ;;
    esac
done
EPISODES=${EPISODES:-100}
R=${R:-runs/results/paper_camera}
OUT=${OUT:-results/paper_camera}
FIG=${FIG:-docs/results/paper_camera}
CARRY=${CARRY:-$OUT/carried}
export OMP_WAIT_POLICY=PASSIVE

ROUND2=$([ "$N_MORE" -gt 0 ] && echo "cortical_more downscale_more" || true)
evaluated() {  # evaluated NAME KIND...: every network's evaluations of that camera are written
    local name=$1 kind; shift
    for kind in "$@"; do
        [ -f $OUT/$name/vision_$kind.h5 ] && [ -f $OUT/$name/tablev_$kind.h5 ] || return 1
    done
}
carry() {  # every unfinished training's partial file into CARRY, and every finished first-round
    # network a round 2 still starts from; those no longer needed out
    local partial name kind model
    mkdir -p "$CARRY"
    for partial in "$R"/*/resnet64_*.h5.partial; do
        [ -f "$partial" ] || continue
        name=$(basename "$(dirname "$partial")")
        kind=$(basename "$partial" .h5.partial); kind=${kind#resnet64_}
        if .venv/bin/python -c "import sys; from retinakit.artifacts import is_being_written as w
sys.exit(w(sys.argv[1]))" "$partial"; then
            cp "$partial" "$CARRY/${name}_resnet64_$kind.partial.h5"
            echo "carried $partial -> $CARRY/${name}_resnet64_$kind.partial.h5"
        else
            echo "$partial: a training is writing it; stop it first (kill -TERM)" >&2; exit 1
        fi
    done
    for model in "$R"/*/resnet64_cortical.h5 "$R"/*/resnet64_downscale.h5; do
        [ -f "$model" ] && [ "$N_MORE" -gt 0 ] || continue
        name=$(basename "$(dirname "$model")"); kind=$(basename "$model" .h5); kind=${kind#resnet64_}
        evaluated $name ${kind}_more && continue
        cp "$model" "$CARRY/${name}_resnet64_$kind.h5"
        echo "carried $model -> $CARRY/${name}_resnet64_$kind.h5 (round 2 starts from it)"
    done
    for partial in "$CARRY"/*_resnet64_*.partial.h5; do
        [ -f "$partial" ] || continue
        name=$(basename "$partial" .partial.h5); kind=${name##*_resnet64_}; name=${name%%_resnet64_*}
        if evaluated $name $kind; then rm "$partial"; echo "removed $partial (evaluated)"; fi
    done
    for model in "$CARRY"/*_resnet64_cortical.h5 "$CARRY"/*_resnet64_downscale.h5; do
        [ -f "$model" ] || continue
        name=$(basename "$model" .h5); kind=${name##*_resnet64_}; name=${name%%_resnet64_*}
        if evaluated $name ${kind}_more; then rm "$model"; echo "removed $model (round 2 evaluated)"; fi
    done
    echo "next: make results-tables (RESULTS.md shows the carried trainings), then commit $CARRY"
}
if [ "${1:-}" = carry ]; then carry; exit 0; fi

camera() {  # camera NAME WIDTH HEIGHT NODES SCALE [retina build options...]: the data
    local name=$1 w=$2 h=$3 nodes=$4 scale=$5; shift 5
    local d=$R/$name
    mkdir -p "$d" "$OUT/$name"
    [ -f $d/retina.h5 ] || $RK retina build --nodes $nodes --seed 0 --width $w --height $h "$@" \
        --out $d/retina.h5
    local c="--width $w --height $h --workers $WORKERS --retina $d/retina.h5 --scale $scale --also-downscale"
    [ -f $d/random.h5 ] || $RK collect --n $N_RANDOM --seed 30 $c --out $d/random.h5 --resume
    [ -f $d/guided.h5 ] || $RK collect --n $N_GUIDED --seed 31 $c --policy $A --policy-fraction 1 \
        --out $d/guided.h5 --resume
    [ "$N_MORE" -eq 0 ] || [ -f $d/guided_more.h5 ] || $RK collect --n $N_MORE --seed 32 $c \
        --policy $A --policy-fraction 1 --out $d/guided_more.h5 --resume
}
suffix() {  # suffix KIND: of the data files of that kind (the cortical ones have none)
    [ $1 = cortical ] || echo _downscale
}
first_round_data() {  # first_round_data NAME KIND: the random and guided images, merged
    local d=$R/$1 s=$(suffix $2)
    [ -f $d/all_$2.h5 ] || $RK merge $d/random$s.h5 $d/guided$s.h5 --out $d/all_$2.h5
}
network() {  # network NAME WIDTH HEIGHT KIND: ResNet64 on the cortical or downscale images
    local name=$1 w=$2 h=$3 kind=$4 d=$R/$1
    evaluated $name $kind && return
    first_round_data $name $kind
    train_and_assess $name $w $h $kind $d/all_$kind.h5
}
finetune() {  # finetune NAME WIDTH HEIGHT KIND: round 2, that network on more guided images
    local name=$1 w=$2 h=$3 kind=$4 d=$R/$1
    evaluated $name ${kind}_more && return
    first_round_data $name $kind
    [ -f $d/more_$kind.h5 ] || $RK merge $d/all_$kind.h5 $d/guided_more$(suffix $kind).h5 \
        --out $d/more_$kind.h5
    # on a machine after the one that trained it, the first-round network comes from CARRY
    [ -f $d/resnet64_$kind.h5 ] || cp $CARRY/${name}_resnet64_$kind.h5 $d/resnet64_$kind.h5
    train_and_assess $name $w $h ${kind}_more $d/more_$kind.h5 \
        --init-from $d/resnet64_$kind.h5 --lr $FINETUNE_LR
}
train_and_assess() {  # train_and_assess NAME WIDTH HEIGHT NET DATA [train-vision options...]:
    # ResNet64 NET trained on DATA (to convergence), its held-out evaluation and Table V
    local name=$1 w=$2 h=$3 net=$4 data=$5; shift 5
    local d=$R/$name o=$OUT/$name carried=$CARRY/${name}_resnet64_$net.partial.h5
    if [ ! -f $d/resnet64_$net.h5 ] && [ ! -f $d/resnet64_$net.h5.partial ] \
        && [ -f $carried ]; then  # a training carried from another machine goes on
        cp $carried $d/resnet64_$net.h5.partial
    fi
    $RK train-vision $data --arch resnet64 --epochs $EPOCHS --lr-patience $PATIENCE \
        --min-lr $MIN_LR --precision $PRECISION --seed 0 --num-threads $THREADS \
        --out $d/resnet64_$net.h5 --resume "$@"
    [ -f $o/vision_$net.h5 ] || $RK evaluate $d/resnet64_$net.h5 --data $data \
        --num-threads $THREADS --out $o/vision_$net.h5 --figures $FIG/$name/$net
    [ -f $o/tablev_$net.h5 ] || $RK evaluate $A --locator vision \
        --vision $d/resnet64_$net.h5 --width $w --height $h --episodes $EPISODES --steps 5 \
        --num-threads $THREADS --out $o/tablev_$net.h5
}
data() {  # data NAME ...: the camera's data, unless both its networks are evaluated; one run
    # at a time (flock), so that a run beside it finds the files made
    evaluated $1 cortical downscale $ROUND2 && return
    mkdir -p $R
    ( flock 9; camera "$@" ) 9> $R/$1.lock
}
on_camera() {  # on_camera NAME: this run goes through that camera (CAMERAS)
    [[ " $CAMERAS " == *" $1 "* ]]
}
zoo_entry() {  # the zoo's resnet64_retina50k (ZOO=0 skips it, e.g. in smoke runs): the 50k-retina
    # locator of the last round, self-contained, as soon as its evaluations exist (the networks
    # after it take hours each); its card names the evaluations it was added with
    local net=$([ "$N_MORE" -gt 0 ] && echo cortical_more || echo cortical)
    [ "${ZOO:-1}" = 1 ] || return 0
    grep -qs "(tablev_$net.h5" model_cards/resnet64_retina50k/README.md && return
    $RK zoo add resnet64_retina50k $R/1280x800/resnet64_$net.h5 \
        -e $OUT/1280x800/vision_$net.h5 -e $OUT/1280x800/tablev_$net.h5 \
        --description "ResNet64 on 50k-retina cortical images (1280x800 camera, the paper's \
lens, cortex x $SCALE); random + guided blue-cube images$([ $net = cortical ] || echo ", then \
fine-tuned with more guided images")"
}
if on_camera 1280x800; then
    data 1280x800 1280 800 50000 $SCALE --lens-width 926
    for kind in $KINDS; do
        network 1280x800 1280 800 $kind
        [ "$N_MORE" -eq 0 ] || finetune 1280x800 1280 800 $kind
        [ $kind != cortical ] || zoo_entry
    done
fi
if on_camera 320x200; then
    data 320x200 320 200 8000 0.35
    for kind in $KINDS; do
        network 320x200 320 200 $kind
        [ "$N_MORE" -eq 0 ] || finetune 320x200 320 200 $kind
    done
fi
