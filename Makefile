# retinakit entry points. `make demo` and `make test` each set everything up on a fresh machine.
#
#   make demo    the whole pipeline at a tiny scale (minutes on 2 CPU cores), into runs/demo
#   make paper   the paper's scale (100k images, 50k retina, 100k agent steps), into runs/paper;
#                resumable: rerun it after an interruption and it continues where it stopped;
#                BACKEND=ray runs the heavy stages on a Ray cluster (RAY_ADDRESS says which)
#   make test    the test suite          make bench   every benchmark          make lint
VENV ?= .venv
PY := $(VENV)/bin/python
RK := $(VENV)/bin/retinakit
RUNS ?= runs
STAMP := $(VENV)/.installed

.PHONY: install docs lerobot-check test lint demo paper pipeline replay zoo-reference paper-smoke results results-tables zoo-models bench bench-record clean

install: $(STAMP)

# CPU torch 2.13.0 goes in first when no torch is present: a bare torch requirement would pull
# a multi-GB CUDA build. Users with GPUs install their own torch into .venv before this.
# The install also compiles the retina's optional C extension (setup.py); with
# RETINAKIT_REQUIRE_NATIVE=1 in the environment (CI: .ci/run) a failed compile, or an extension
# that does not import, fails the install instead of leaving the torch path alone.
$(STAMP): pyproject.toml setup.py retinakit/retina/_fastretina.c
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[dev,ray,lerobot,minari,docs,hub]"
	test "$$RETINAKIT_REQUIRE_NATIVE" != 1 || $(PY) -c "import sys; \
	    from retinakit.retina import fast; sys.exit(fast.unavailable_reason() or None)"
	touch $(STAMP)

# The suite in TEST_WORKERS processes (pytest-xdist), a test file per worker at a time: the Ray
# tests share one local cluster and stay in one process.
TEST_WORKERS ?= 2
test: install
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile

lint: install
	$(VENV)/bin/ruff check retinakit cli tests scripts

bench: install
	$(RK) bench artifacts
	$(RK) bench env
	$(RK) bench retina
	$(RK) bench vision
	$(RK) bench agent
	$(RK) bench loop
	$(RK) bench ray
	$(RK) bench cli

# The same benches, their figures saved with the machine's state in results/bench/ (RESULTS.md's
# benchmark table is printed from these files by `make results-tables`).
BENCH_OUT ?= results/bench
ZOO_RESNET64 := model_cards/resnet64_retina/resnet64_retina.h5
# glibc's malloc settings as they come, beside the two records the freed-memory ones speed up;
# agent_threads1.json: torch on one thread, beside agent.json's every core (which also times
# its loop on one thread in alternating rounds: --compare-threads)
GLIBC_MALLOC := MALLOC_MMAP_MAX_=65536 MALLOC_TRIM_THRESHOLD_=131072
bench-record: install
	$(RK) bench artifacts --json $(BENCH_OUT)/artifacts.json
	$(RK) bench env --image-steps 30 --collect-n 120 --json $(BENCH_OUT)/env.json
	$(RK) bench retina --lens-width 926 --json $(BENCH_OUT)/retina.json
	$(RK) bench vision --height 42 --width 76 --batch-size 64 --steps 6 --warmup 2 \
	    --json $(BENCH_OUT)/vision.json
	$(RK) bench vision --height 54 --width 104 --precision fp32 --steps 6 --warmup 2 \
	    --json $(BENCH_OUT)/vision_1280x800_x0.2.json
	$(GLIBC_MALLOC) $(RK) bench vision --height 54 --width 104 --precision fp32 --steps 6 \
	    --warmup 2 --json $(BENCH_OUT)/vision_1280x800_x0.2_glibc_malloc.json
	$(RK) bench vision --precision fp32 --steps 3 --json $(BENCH_OUT)/vision_paper_x0.7.json
	$(RK) bench agent --vision $(ZOO_RESNET64) --states oracle,features --updates 300 \
	    --train-steps 1000 --compare-threads 1 --json $(BENCH_OUT)/agent.json
	$(RK) bench agent --vision $(ZOO_RESNET64) --states oracle,features --updates 300 \
	    --train-steps 1000 --threads 1 --json $(BENCH_OUT)/agent_threads1.json
	$(RK) bench agent --vision $(ZOO_RESNET64) --states features --envs 2 --updates 300 \
	    --train-steps 400 --json $(BENCH_OUT)/agent_envs2.json
	$(GLIBC_MALLOC) $(RK) bench agent --vision $(ZOO_RESNET64) --states features --envs 2 \
	    --updates 300 --train-steps 400 --json $(BENCH_OUT)/agent_envs2_glibc_malloc.json
	$(RK) bench ray --scaling 1000,10000 --json $(BENCH_OUT)/ray.json
	$(RK) bench cli --repeats 5 --json $(BENCH_OUT)/cli.json

# Rewrite every table of RESULTS.md (and README.md's summary) from the files the repository
# ships (results/, zoo cards); tests/test_results_tables.py checks that the committed files are
# what this gives (`retinakit report --check`).
results-tables: install
	$(RK) report --write

# ---------------------------------------------------------------------------------------------
# Pipelines. One recipe, two scales. Each stage is a file target, so an interrupted run picks up
# where it stopped (long stages also get --resume, which continues their .partial file). A stage
# refuses to overwrite an existing output unless told: make runs a recipe only when its target is
# missing or older than its inputs, so the short, non-resumable stages get --force.
# ---------------------------------------------------------------------------------------------
demo: install
	$(MAKE) --no-print-directory pipeline RUN=$(RUNS)/demo N=600 WIDTH=320 HEIGHT=200 NODES=8000 \
	    SCALE=0.35 EPOCHS=4 AGENT_STEPS=3000 EVAL_EVERY=1000 LEARNING_STARTS=500 EPISODES=100 \
	    VISION_EPISODES=20 KEEP_IMAGES=1
	$(MAKE) --no-print-directory zoo-reference RUN=$(RUNS)/demo
	$(MAKE) --no-print-directory replay RUN=$(RUNS)/demo WIDTH=320 HEIGHT=200
	@echo "demo artifacts, figures and cards: $(RUNS)/demo"
	@echo "its video: $(RUNS)/demo/replay.mp4; its training curves: tensorboard --logdir $(RUNS)/demo"

# `make paper N=... EPOCHS=...`: any of its settings can be given on the command line.
paper_arg = $(if $(filter command line,$(origin $(1))),$($(1)),$(2))
paper: install
	$(MAKE) --no-print-directory pipeline RUN=$(call paper_arg,RUN,$(RUNS)/paper) \
	    N=$(call paper_arg,N,100000) WIDTH=1280 HEIGHT=800 NODES=50000 LENS=926 \
	    SCALE=$(call paper_arg,SCALE,0.7) EPOCHS=$(call paper_arg,EPOCHS,50) \
	    AGENT_STEPS=$(call paper_arg,AGENT_STEPS,100000) \
	    EVAL_EVERY=$(call paper_arg,EVAL_EVERY,5000) \
	    LEARNING_STARTS=$(call paper_arg,LEARNING_STARTS,2000) \
	    EPISODES=$(call paper_arg,EPISODES,100) \
	    VISION_EPISODES=$(call paper_arg,VISION_EPISODES,100) KEEP_IMAGES=0
	@echo "paper-scale artifacts, figures and cards: $(call paper_arg,RUN,$(RUNS)/paper)"

# The paper's pipeline at 1280x800 with the 50k retina, every stage, at a toy size (about two
# minutes here; CI runs it): collect --retina --also-downscale, both ResNets, the agent, Table V
# with the vision locator, export and the zoo.
paper-smoke: install
	$(MAKE) --no-print-directory paper RUN=$(RUNS)/paper_smoke N=30 EPOCHS=1 AGENT_STEPS=300 \
	    EVAL_EVERY=150 LEARNING_STARTS=100 EPISODES=5 VISION_EPISODES=3

RUN ?= $(RUNS)/demo
SEED ?= 0
WORKERS ?= 2
ARCH ?= resnet64
# Stop a ResNet's training once converged: at the plateau that would take its learning rate below
# MIN_LR (0: every epoch; e.g. 1e-4 after two drops from 0.01). EPOCHS stays the upper bound.
MIN_LR ?= 0
# fp32 (the paper's), or bf16: mixed precision, ~2x faster on CPUs with AMX/AVX512-BF16 and GPUs.
PRECISION ?= fp32
# local (this machine's processes) or ray (a Ray cluster: RAY_ADDRESS=auto or HOST:PORT, else one
# started for each stage); the heavy stages run there, the artifacts are the same.
BACKEND ?= local
BK := --backend $(BACKEND)
# The resumable stages' flag: --resume finishes an interrupted run (its .partial file, or
# train-agent's .checkpoint folder); a target that is there but older than its inputs, with no
# run to finish, is made again (--force: make runs a recipe only for a missing or stale target).
REBUILD = $(if $(wildcard $@),$(if $(wildcard $@.partial $@.checkpoint),--resume,--force),--resume)

pipeline: $(RUN)/exported/.done
	@$(RK) zoo list --root $(RUN)/zoo

# LENS: the lens width in px (the paper's 50k retina: ~926 px); empty = DESIGN.md's dist_5 rule.
$(RUN)/retina.h5:
	$(RK) retina build --force --nodes $(NODES) --seed $(SEED) --width $(WIDTH) --height $(HEIGHT) \
	    $(if $(LENS),--lens-width $(LENS)) --out $@

ifeq ($(KEEP_IMAGES),1)
# Small scale: keep the camera images, convert them, and make the plain-downscale baseline too.
$(RUN)/images.h5:
	$(RK) collect --n $(N) --seed $(SEED) --width $(WIDTH) --height $(HEIGHT) --workers $(WORKERS) \
	    $(BK) --out $@ $(REBUILD)
$(RUN)/cortical.h5: $(RUN)/images.h5 $(RUN)/retina.h5
	$(RK) convert $< --retina $(RUN)/retina.h5 --scale $(SCALE) $(BK) --out $@ $(REBUILD)
	$(RK) retina show $(RUN)/retina.h5 --image $< --index 3 --scale $(SCALE) --out $(RUN)/figures/retina.png
$(RUN)/downscaled.h5: $(RUN)/images.h5 $(RUN)/cortical.h5
	$(RK) convert $< --downscale --like $(RUN)/cortical.h5 $(BK) --out $@ $(REBUILD)
DOWNSCALED := $(RUN)/downscaled.h5
else
# Paper scale: 100k full-size frames are ~300 GB raw, so collect writes cortical images directly,
# and the plain-downscale baseline of the same frames beside them (cortical_downscale.h5).
$(RUN)/cortical.h5: $(RUN)/retina.h5
	$(RK) collect --n $(N) --seed $(SEED) --width $(WIDTH) --height $(HEIGHT) --workers $(WORKERS) \
	    $(BK) --retina $< --scale $(SCALE) --also-downscale --out $@ $(REBUILD)
$(RUN)/cortical_downscale.h5: $(RUN)/cortical.h5
	@test -f $@ || { echo "$@ is written with $<: delete $< and rerun"; exit 1; }
DOWNSCALED := $(RUN)/cortical_downscale.h5
endif
BASELINE := $(RUN)/baseline_eval.h5

$(RUN)/vision.h5: $(RUN)/cortical.h5
	$(RK) train-vision $< --arch $(ARCH) --epochs $(EPOCHS) --min-lr $(MIN_LR) --seed $(SEED) \
	    --precision $(PRECISION) $(BK) --out $@ $(REBUILD)
$(RUN)/vision_eval.h5: $(RUN)/vision.h5
	$(RK) evaluate --force $< --data $(RUN)/cortical.h5 $(BK) --out $@ --figures $(RUN)/figures/vision
$(RUN)/baseline.h5: $(DOWNSCALED)
	$(RK) train-vision $< --arch $(ARCH) --epochs $(EPOCHS) --min-lr $(MIN_LR) --seed $(SEED) \
	    --precision $(PRECISION) $(BK) --out $@ $(REBUILD)
$(RUN)/baseline_eval.h5: $(RUN)/baseline.h5
	$(RK) evaluate --force $< --data $(DOWNSCALED) $(BK) --out $@ --figures $(RUN)/figures/baseline

$(RUN)/agent.h5:
	$(RK) train-agent --state dynamics --steps $(AGENT_STEPS) --seed $(SEED) --eval-every $(EVAL_EVERY) \
	    --learning-starts $(LEARNING_STARTS) $(BK) --out $@ $(REBUILD)
$(RUN)/agent_eval.h5: $(RUN)/agent.h5
	$(RK) evaluate --force $< --episodes $(EPISODES) --steps 5 $(BK) --out $@ \
	    --video $(RUN)/figures/agent_episode.png
$(RUN)/agent_vision_eval.h5: $(RUN)/agent.h5 $(RUN)/vision.h5
	$(RK) evaluate --force $< --locator vision --vision $(RUN)/vision.h5 --width $(WIDTH) --height $(HEIGHT) \
	    --episodes $(VISION_EPISODES) --steps 5 $(BK) --out $@

# A browser-playable video (H.264) of the run's agent centring the target where the run's own
# retina and ResNet locate it: camera, cortical and back-projected images, step by step.
replay: $(RUN)/replay.mp4
$(RUN)/replay.mp4: $(RUN)/agent.h5 $(RUN)/vision.h5
	$(RK) evaluate $(RUN)/agent.h5 --locator vision --vision $(RUN)/vision.h5 --width $(WIDTH) \
	    --height $(HEIGHT) --episodes 2 --steps 5 --video $@ --video-episodes 2

$(RUN)/exported/.done: $(RUN)/vision_eval.h5 $(RUN)/agent_eval.h5 $(RUN)/agent_vision_eval.h5 $(BASELINE)
	$(RK) export --force $(RUN)/vision.h5 --format torchscript --out $(RUN)/exported
	$(RK) export --force $(RUN)/agent.h5 --format onnx --out $(RUN)/exported
	$(RK) zoo add resnet64_retina $(RUN)/vision.h5 -e $(RUN)/vision_eval.h5 --root $(RUN)/zoo \
	    --description "ResNet64 on cortical images"
	$(RK) zoo add ddpg_dynamics $(RUN)/agent.h5 -e $(RUN)/agent_eval.h5 -e $(RUN)/agent_vision_eval.h5 \
	    --root $(RUN)/zoo --description "DDPG on [u, v, x, y]"
	touch $@

# The docs site into site/ (mkdocs.yml; --strict: a broken link or a missing page fails it). The
# CLI reference is generated from the Typer app as it builds. CI runs it.
docs: install
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir site

# LeRobot's own reader on a LeRobot export of the demo's images (or, without a demo, of a tiny
# collection), in an environment of its own: lerobot 0.4.4 (the last for Python 3.11) needs
# torch < 2.11, retinakit's is 2.13, so it cannot share .venv. CI runs it after `make demo`.
LEROBOT_VENV ?= .venv-lerobot
LEROBOT_CHECK := $(RUNS)/lerobot_check
LEROBOT_SOURCE = $(firstword $(wildcard $(RUNS)/demo/images.h5) $(LEROBOT_CHECK)/images.h5)
lerobot-check: install
	test -x $(LEROBOT_VENV)/bin/python || python3 -m venv $(LEROBOT_VENV)
	$(LEROBOT_VENV)/bin/python -c "import lerobot, h5py" 2>/dev/null || \
	    $(LEROBOT_VENV)/bin/python -m pip install --quiet "lerobot==0.4.4" h5py
	@mkdir -p $(LEROBOT_CHECK)
	test -f $(LEROBOT_SOURCE) || $(RK) collect --n 40 --episode-length 10 --width 64 \
	    --height 40 --renderer tiny --out $(LEROBOT_SOURCE)
	$(RK) export-dataset $(LEROBOT_SOURCE) --format lerobot --out $(LEROBOT_CHECK)/lerobot --force
	$(LEROBOT_VENV)/bin/python tests/lerobot_reader_check.py $(LEROBOT_CHECK)/lerobot $(LEROBOT_SOURCE)

# The demo's models are tiny (minutes of training); the zoo's are the real results. Run the zoo's
# dynamics agent by the paper's protocol (fewer episodes) with the oracle, the cube-only locator,
# and the any-object locator on shapes it never saw (25 fixations per frame, as RESULTS.md has it),
# so a newcomer sees both side by side.
ZOO := model_cards
ZOO_EPISODES ?= 30
zoo-reference: install
	@mkdir -p $(RUN)/zoo_reference
	@echo "== the zoo's reference models ($(ZOO_EPISODES) episodes x 5 steps; RESULTS.md: 100) =="
	$(RK) evaluate --force $(ZOO)/ddpg_dynamics/ddpg_dynamics.h5 --episodes $(ZOO_EPISODES) --steps 5 \
	    --out $(RUN)/zoo_reference/oracle.h5
	$(RK) evaluate --force $(ZOO)/ddpg_dynamics/ddpg_dynamics.h5 --locator vision \
	    --vision $(ZOO)/resnet64_retina/resnet64_retina.h5 --width 320 --height 200 \
	    --episodes $(ZOO_EPISODES) --steps 5 --out $(RUN)/zoo_reference/cube_only.h5
	$(RK) evaluate --force $(ZOO)/ddpg_dynamics/ddpg_dynamics.h5 --locator vision \
	    --vision $(ZOO)/resnet64_retina_anyobject/resnet64_retina_anyobject.h5 --width 320 \
	    --height 200 --object random-test --fixations 25 --episodes $(ZOO_EPISODES) --steps 5 \
	    --out $(RUN)/zoo_reference/anyobject_unseen.h5

# The runs behind RESULTS.md's tables, one experiment file each (experiments/*.yaml; days on
# this 2-core CPU: each run does only what is missing or stale, and resumes what was cut
# short), then the tables themselves. `retinakit run experiments/X.yaml --dry-run` shows a plan.
EXPERIMENTS := table5 fig8 paper_camera any_object tracking
results: install
	for e in $(EXPERIMENTS); do $(RK) run experiments/$$e.yaml $(BK) || exit 1; done
	$(RK) report --write

# The zoo's models (model_cards/): the card stages of the experiments that make them, with
# everything they need (`--only` runs a stage and what it needs that is missing or stale).
zoo-models: install
	$(RK) run experiments/table5.yaml $(BK) --only ddpg_dynamics --only resnet64_retina \
	    --only resnet128_retina --only resnet64_downscale
	$(RK) run experiments/fig8.yaml $(BK) --only ddpg_resnet64_features \
	    --only ddpg_resnet128_features
	$(RK) run experiments/paper_camera.yaml $(BK) --only resnet64_retina50k
	$(RK) run experiments/any_object.yaml $(BK) --only resnet64_retina_anyobject

clean:
	rm -rf $(RUNS) .pytest_cache .ruff_cache build dist *.egg-info
