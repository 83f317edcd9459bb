PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo quick test test-fast lint mutants bench scenes scenes-deps clean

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

clean:
	rm -rf $(VENV) runs
