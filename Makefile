PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo quick test bench scenes scenes-deps clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m experiments.train_atc
	$(PY) -m experiments.transfer_kth

quick: $(STAMP)
	$(PY) -m experiments.train_atc --preset quick --out runs/quick_atc
	$(PY) -m experiments.transfer_kth --priors runs/quick_atc --out runs/quick_kth

test: $(STAMP)
	$(PY) -m pytest -q

scenes-deps: $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,scenes]'
	$(PY) -m pip install --quiet --no-deps 'jupedsim>=1.4,<1.5'

scenes: scenes-deps
	$(PY) -m experiments.make_scenes

bench: $(STAMP)
	$(PY) -m experiments.bench

clean:
	rm -rf $(VENV) runs
