# make demo: create .venv if missing, install, run the paper's procedure on simulated data.
# make test: create .venv if missing, install dev extras, lint, run the tests.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test test-nojit typecheck bench lint clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(VENV)/.installed $@

demo: $(VENV)/.installed
	$(BIN)/ahrskit demo --out report

test: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -q
	$(MAKE) test-nojit

# The non-kernel half of the suite with every kernel run as plain Python (the kernels'
# own tests compare JIT and JIT-off explicitly; running them all as Python would take long).
NOJIT_TESTS := tests/test_jit.py tests/test_quaternion.py tests/test_validation.py \
	tests/test_sensors.py tests/test_metrics.py tests/test_io.py tests/test_calibration_imu.py
test-nojit: $(VENV)/.installed-dev
	AHRSKIT_DISABLE_JIT=1 $(BIN)/python -m pytest -q -p no:cacheprovider $(NOJIT_TESTS)

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check .

# mypy on src/ ([tool.mypy] in pyproject.toml); also part of `make test`
typecheck: $(VENV)/.installed-dev
	$(BIN)/mypy

bench: $(VENV)/.installed-dev
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) report build *.egg-info src/*.egg-info
	find . -path ./$(VENV) -prune -o \( -name '*.nbi' -o -name '*.nbc' -o -name kernel-sources.sha256 \) -type f -print0 | xargs -0 rm -f
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -print0 | xargs -0 rm -rf
