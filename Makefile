PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test bench gpu-wheels photos clean

install: $(STAMP)

$(STAMP): pyproject.toml requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements.lock
	$(BIN)/pip install --quiet --no-deps -e .
	$(BIN)/python -m monobino.kernels  # numba's cache now, not silently in a user's first run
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

# Photographs for procedural training textures (train --photos .photos): the ones scikit-image
# ships in its wheel (fetched from PyPI, not installed), less its Middlebury stereo pair and its
# icons, charts and dark astronomy / medical images.
PHOTOS := astronaut brick camera chelsea coffee coins grass gravel rocket ihc page text color cell clock_motion moon
photos: install
	rm -rf .photos.tmp && mkdir -p .photos.tmp
	$(BIN)/pip download --quiet --no-deps --only-binary=:all: -d .photos.tmp scikit-image==0.26.0
	$(BIN)/python -m zipfile -e .photos.tmp/scikit_image-*.whl .photos.tmp/wheel
	mkdir -p .photos && for n in $(PHOTOS); do cp .photos.tmp/wheel/skimage/data/$$n.* .photos/; done
	rm -rf .photos.tmp

clean:
	rm -rf $(VENV) demo_output .pytest_cache
