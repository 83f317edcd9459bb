PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PEER_VENV ?= .venv-peer
# glibc malloc asks for transparent huge pages: without it each CPU train step
# page-faults in its 3.5 GB of temporaries anew (benchmarks/speed.md). A value of
# your own is kept; other systems ignore it.
export GLIBC_TUNABLES ?= glibc.malloc.hugetlb=1
# XLA's CPU backend runs elementwise work (batch norm, ReLU, concatenations)
# and reductions (batch statistics) as YNNPACK fusions, vectorised and on all
# cores. Elementwise alone made XLA split each reduction into a slow
# reduce-window; with both, the 2-core machine's train step read 3.3 to 3.7 s
# against 3.6 to 4.9 s with elementwise alone (benchmarks/speed.md). Only for the
# jobs, not the tests; a value of your own is kept.
JOB_XLA_FLAGS ?= --xla_cpu_experimental_ynn_fusion_type=eltwise,reduce
demo quick bench bench-peer scenes: export XLA_FLAGS ?= $(JOB_XLA_FLAGS)

.PHONY: demo quick test test-fast lint docs mutants bench bench-peer peer-env scenes scenes-deps clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,lint,docs]'
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m experiments.train_atc
	$(PY) -m experiments.transfer_kth

quick: $(STAMP)
	$(PY) -m experiments.train_atc --preset quick --workdir runs/quick_atc
	$(PY) -m experiments.transfer_kth --preset quick --set priors=runs/quick_atc --workdir runs/quick_kth

test: $(STAMP)
	$(PY) -m pytest -q

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

# The CLI reference from the parser, and the API reference from the docstrings (every public module).
API_MODULES = bff_jax $(filter-out bff_jax._% bff_jax.__%,$(subst /,.,$(basename $(wildcard bff_jax/*.py)))) \
	bff_jax.io bff_jax.prior bff_jax.predict bff_jax.scenes bff_jax.cli
docs: $(STAMP)
	$(PY) docs/make_cli_reference.py
	$(VENV)/bin/pdoc --docformat google --output-directory docs/api $(API_MODULES)

mutants: $(STAMP)
	$(PY) tests/mutants.py

scenes-deps: $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,lint,scenes]'
	$(PY) -m pip install --quiet --no-deps 'jupedsim>=1.4,<1.5'

scenes: scenes-deps
	$(PY) -m experiments.make_scenes

bench: $(STAMP)
	$(PY) -m benchmarks.bench

# A throwaway environment with PyTorch for the bench's peer section; never a project dependency. On this
# project's machines pip finds the CPU wheel of torch 2.13.0 on disk; from plain PyPI the same pin is the
# CUDA build (several GB): add --index-url https://download.pytorch.org/whl/cpu there.
peer-env: $(PEER_VENV)/.installed

$(PEER_VENV)/.installed:
	$(PYTHON) -m venv $(PEER_VENV)
	$(PEER_VENV)/bin/python -m pip install --quiet 'torch==2.13.0' numpy
	touch $@

bench-peer: $(STAMP) peer-env
	$(PY) -m benchmarks.bench --set sections=peer --set peer_python=$(PEER_VENV)/bin/python --workdir runs/bench_peer

clean:
	rm -rf $(VENV) $(PEER_VENV) runs
