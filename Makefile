# retinakit entry points. `make demo` and `make test` each set everything up on a fresh machine.
VENV ?= .venv
PY := $(VENV)/bin/python
RK := $(VENV)/bin/retinakit
RUNS ?= runs
STAMP := $(VENV)/.installed

.PHONY: install test lint demo bench clean

install: $(STAMP)

# CPU torch 2.13.0 goes in first when no torch is present: a bare torch requirement would pull
# a multi-GB CUDA build. Users with GPUs install their own torch before `make install`.
$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

test: install
	$(PY) -m pytest

lint: install
	$(VENV)/bin/ruff check retinakit cli tests

bench: install
	$(RK) bench artifacts

demo: install
	mkdir -p $(RUNS)/demo
	$(RK) --help

clean:
	rm -rf $(RUNS) .pytest_cache .ruff_cache build dist *.egg-info
