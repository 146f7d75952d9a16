# Two entry points: `make test` and `make run`. Both build .venv from scratch
# when it is missing and are no-ops for setup when it is current.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Warp's compiled kernels (the [gpu] extra's MuJoCo-Warp tests): kept in the venv, so a fresh clone
# compiles them once (~40 s on 2 cores) and later runs reuse them; `make clean-venv` drops them too.
export WARP_CACHE_PATH ?= $(abspath $(VENV))/warp-cache

.PHONY: test run bench lint setup clean-venv

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[pipeline,dev,gpu]'
	touch $(STAMP)

# Two workers, one test module each at a time (a module's fixtures are built once; tests/conftest.py starts
# the long pipeline modules first): much of the suite is single-threaded imports and subprocess starts.
# With the TorchScript ONNX export, 390 s on 2 cores against 901 s for one worker and dynamo's export.
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --durations=15

run: $(STAMP)
	$(BIN)/pipeline run --profile cpu

bench: $(STAMP)
	@set -e; for b in benchmarks/*.py; do echo "== $$b"; $(BIN)/python $$b; done

lint: $(STAMP)
	$(BIN)/ruff check .

clean-venv:
	rm -rf $(VENV)
