# retinakit entry points. `make demo` and `make test` each set everything up on a fresh machine.
#
#   make demo    the whole pipeline at a tiny scale (minutes on 2 CPU cores), into runs/demo
#   make paper   the paper's scale (100k images, 50k retina, 100k agent steps), into runs/paper;
#                resumable: rerun it after an interruption and it continues where it stopped;
#                BACKEND=ray runs its independent stages at once on a Ray cluster (RAY_ADDRESS)
#   make test    the test suite          make bench   every benchmark          make lint
VENV ?= .venv
PY := $(VENV)/bin/python
RK := $(VENV)/bin/retinakit
RUNS ?= runs
STAMP := $(VENV)/.installed

.PHONY: install docs lerobot-check test test-integration lint demo paper replay zoo-reference paper-smoke results results-tables zoo-models bench bench-record clean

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
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile -m "not integration"

# The end-to-end checks (a tutorial's every command, an experiment killed and run again, every
# long stage SIGKILLed anywhere and resumed, the SB3 export loaded by SB3 alone, torch.compile of
# the fused update, agents and networks trained until they learn, Ray fan-out of an
# experiment): the second step of .ci/run.
test-integration: install
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile -m integration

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
# Pipelines: experiment files (experiments/*.yaml) that `retinakit run` plans over the artifacts'
# own lineage. It runs only what is missing or stale (an artifact records another config, or
# other parents, than the file gives now) and resumes what an interruption left, so a stopped
# `make demo` or `make paper` continues where it was when run again. `retinakit run
# experiments/demo.yaml --dry-run` prints the plan; runs/demo/config.yaml is what ran.
# ---------------------------------------------------------------------------------------------
# local (one stage after another) or ray (independent stages at once, a Ray task each:
# RAY_ADDRESS=auto or HOST:PORT, else a Ray instance started for the run); same artifacts.
BACKEND ?= local
BK := --backend $(BACKEND)
RUN_EXP = $(RK) run $(BK)
# A setting given on make's command line, as a -p override of the experiment's params.
param = $(if $(filter command line,$(origin $(1))),-p params.$(2)=$($(1)))

# The whole pipeline at a tiny scale, then the zoo's reference models beside the demo's (the
# demo's are toys; ZOO_EPISODES episodes x 5 steps each, RESULTS.md: 100), then a replay video.
ZOO_EPISODES ?= 30
demo: install
	$(RUN_EXP) experiments/demo.yaml -p out_dir=$(RUNS)/demo $(call param,ZOO_EPISODES,zoo_episodes)
	@$(RK) zoo list --root $(RUNS)/demo/zoo
	@echo "== the zoo's reference models: zoo_* above ($(ZOO_EPISODES) episodes x 5 steps; RESULTS.md: 100) =="
	@echo "demo artifacts, figures and cards: $(RUNS)/demo"
	@echo "its video: $(RUNS)/demo/replay.mp4; its training curves: tensorboard --logdir $(RUNS)/demo"

# Parts of the demo: the zoo's reference models only, or the replay video (and what it needs).
zoo-reference: install
	$(RUN_EXP) experiments/demo.yaml -p out_dir=$(RUNS)/demo --only zoo_oracle \
	    --only zoo_cube_only --only zoo_anyobject_unseen
replay: install
	$(RUN_EXP) experiments/demo.yaml -p out_dir=$(RUNS)/demo --only replay

# `make paper N=... EPOCHS=...`: any of its params can be given on the command line (RUN: the
# out_dir). PRECISION=bf16: mixed precision, ~2x faster on CPUs with AMX/AVX512-BF16 and GPUs;
# MIN_LR=1e-4: a ResNet stops at the plateau that would take its learning rate below it.
PAPER_RUN = $(if $(filter command line,$(origin RUN)),$(RUN),$(RUNS)/paper)
PAPER_PARAMS = $(call param,N,n) $(call param,SCALE,scale) $(call param,EPOCHS,epochs) \
    $(call param,AGENT_STEPS,agent_steps) $(call param,EVAL_EVERY,eval_every) \
    $(call param,LEARNING_STARTS,learning_starts) $(call param,EPISODES,episodes) \
    $(call param,VISION_EPISODES,vision_episodes) $(call param,MIN_LR,min_lr) \
    $(call param,PRECISION,precision) $(call param,ARCH,arch) $(call param,SEED,seed)
paper: install
	$(RUN_EXP) experiments/paper.yaml -p out_dir=$(PAPER_RUN) $(PAPER_PARAMS)
	@$(RK) zoo list --root $(PAPER_RUN)/zoo
	@echo "paper-scale artifacts, figures and cards: $(PAPER_RUN)"

# The paper's pipeline at 1280x800 with the 50k retina, every stage, at a toy size (about two
# minutes here; CI runs it): collect through the retina with the downscale beside it, both
# ResNets, the agent, Table V with the vision locator, export and the zoo.
paper-smoke: install
	$(MAKE) --no-print-directory paper RUN=$(RUNS)/paper_smoke N=30 EPOCHS=1 AGENT_STEPS=300 \
	    EVAL_EVERY=150 LEARNING_STARTS=100 EPISODES=5 VISION_EPISODES=3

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
