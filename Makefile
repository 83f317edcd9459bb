PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PEER_VENV ?= .venv-peer
# glibc malloc asks for transparent huge pages: without it each CPU train step
# page-faults in its 3.5 GB of temporaries anew (docs/speed.md). A value of
# your own is kept; other systems ignore it.
export GLIBC_TUNABLES ?= glibc.malloc.hugetlb=1
# XLA's CPU backend runs elementwise work (batch norm, ReLU, concatenations)
# and reductions (batch statistics) as YNNPACK fusions, vectorised and on all
# cores. Elementwise alone made XLA split each reduction into a slow
# reduce-window; with both, the 2-core machine's train step read 3.3 to 3.7 s
# against 3.6 to 4.9 s with elementwise alone (docs/speed.md). Only for the
# jobs, not the tests; a value of your own is kept.
JOB_XLA_FLAGS ?= --xla_cpu_experimental_ynn_fusion_type=eltwise,reduce
demo quick bench bench-peer scenes: export XLA_FLAGS ?= $(JOB_XLA_FLAGS)

.PHONY: demo quick test test-fast lint mutants bench bench-peer peer-env scenes scenes-deps clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,lint]'
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m experiments.train_atc
	$(PY) -m experiments.transfer_kth

quick: $(STAMP)
	$(PY) -m experiments.train_atc --preset quick --out runs/quick_atc
	$(PY) -m experiments.transfer_kth --priors runs/quick_atc --out runs/quick_kth

test: $(STAMP)
	$(PY) -m pytest -q

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

mutants: $(STAMP)
	$(PY) tests/mutants.py

scenes-deps: $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,lint,scenes]'
	$(PY) -m pip install --quiet --no-deps 'jupedsim>=1.4,<1.5'

scenes: scenes-deps
	$(PY) -m experiments.make_scenes

bench: $(STAMP)
	$(PY) -m experiments.bench

# A throwaway environment with PyTorch for the bench's peer section; never a project dependency. On this
# project's machines pip finds the CPU wheel of torch 2.13.0 on disk; from plain PyPI the same pin is the
# CUDA build (several GB): add --index-url https://download.pytorch.org/whl/cpu there.
peer-env: $(PEER_VENV)/.installed

$(PEER_VENV)/.installed:
	$(PYTHON) -m venv $(PEER_VENV)
	$(PEER_VENV)/bin/python -m pip install --quiet 'torch==2.13.0' numpy
	touch $@

bench-peer: $(STAMP) peer-env
	$(PY) -m experiments.bench --sections peer --peer-python $(PEER_VENV)/bin/python --out runs/bench_peer

clean:
	rm -rf $(VENV) $(PEER_VENV) runs
