# Two entry points do all setup on a fresh machine (Python 3.11, pip, make):
#   make demo   creates .venv if missing, installs kneeopt, runs the main job on bundled data
#   make test   same setup, then the whole test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test bench clean-venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/kneeopt report squat --out out/demo --overwrite

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_inverse_dynamics.py
	$(BIN)/python benchmarks/bench_moment_arms.py
	$(BIN)/python benchmarks/bench_static_optimization.py
	$(BIN)/python benchmarks/bench_opensim.py
	$(BIN)/python benchmarks/bench_mechanism_fit.py
	$(BIN)/python benchmarks/bench_laxity.py
	$(BIN)/python benchmarks/bench_tkr.py

clean-venv:
	rm -rf $(VENV)
