# One-command set-up: every target creates and fills .venv itself when it is missing.
# `make demo` installs only what the demo needs (the runtime, numba and an H.264 encoder for its videos);
# `make test` adds the dev toolchain.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
PIP := $(BIN)/python -m pip install --quiet --disable-pip-version-check
RUNTIME := $(VENV)/.installed-runtime
DEV := $(VENV)/.installed-dev

.PHONY: demo test quick lint bench clean-venv

$(BIN)/python:
	@echo "creating $(VENV) ..."
	@$(PY) -m venv $(VENV)
	@$(PIP) --upgrade pip

$(RUNTIME): pyproject.toml | $(BIN)/python
	@echo "installing mtmc3d, its runtime dependencies, numba and imageio-ffmpeg into $(VENV) (first time only) ..."
	@$(PIP) -e ".[fast,video]"
	@touch $(RUNTIME)

$(DEV): pyproject.toml | $(BIN)/python
	@echo "installing mtmc3d with the dev toolchain into $(VENV) (first time only) ..."
	@$(PIP) -e ".[dev]"
	@$(PIP) --no-deps "trackeval==1.3.0" || echo "trackeval not installed: its cross-check tests will be skipped"
	@touch $(DEV) $(RUNTIME)

demo: $(RUNTIME)
	$(BIN)/mtmc3d demo

test: $(DEV)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/python -m pytest -q

quick: $(DEV)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/python -m pytest -q -m "not slow"

lint: $(DEV)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

clean-venv:
	rm -rf $(VENV)

# The wheel and sdist, installed into a clean venv (no --system-site-packages; pip's cache makes reruns
# fast), then the smoke demo from the installed package. Nothing is uploaded. Separate from `test`.
DIST_TMP ?= /tmp/mtmc3d-dist-check
.PHONY: dist-check
dist-check:
	rm -rf dist $(DIST_TMP) && mkdir -p $(DIST_TMP)
	$(PY) -m venv $(DIST_TMP)/build-venv && $(DIST_TMP)/build-venv/bin/python -m pip install -q build
	$(DIST_TMP)/build-venv/bin/python -m build -q --sdist --wheel -o dist .
	$(PY) -m venv $(DIST_TMP)/venv
	$(DIST_TMP)/venv/bin/python -m pip install -q dist/*.whl
	cd $(DIST_TMP) && $(DIST_TMP)/venv/bin/mtmc3d demo --quick --no-progress >demo.log && tail -3 demo.log
