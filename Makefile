PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test bench clean

install: $(STAMP)

$(STAMP): pyproject.toml requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements.lock
	$(BIN)/pip install --quiet --no-deps -e .
	touch $(STAMP)

demo: install
	$(BIN)/monobino demo --out demo_output

test: install
	$(BIN)/python -m pytest

bench: install
	$(BIN)/python benchmarks/msl_speed.py
	$(BIN)/python benchmarks/msl_density.py
	$(BIN)/python benchmarks/network_speed.py
	$(BIN)/python benchmarks/pipeline_speed.py

clean:
	rm -rf $(VENV) demo_output .pytest_cache
