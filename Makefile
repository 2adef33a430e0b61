PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test bench gpu-wheels clean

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

# Wheels of the packages the GPU machine's image lacks (Python 3.12), for scripts/train_gpu.sh.
gpu-wheels: install
	$(BIN)/pip download --quiet --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
		--platform manylinux2014_x86_64 -d .whl \
		$$(grep -iE '^(tyro|docstring.parser|typeguard)==' requirements.lock)

clean:
	rm -rf $(VENV) demo_output .pytest_cache
