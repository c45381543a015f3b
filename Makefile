# pppkit — two commands: `make demo` (the main job) and `make test` (the tests).
# Each sets up .venv with pip on a fresh machine, then runs. The demo needs only the package's
# own dependencies; tests, benchmarks and the export/tensorboard tests add the extras.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
CORE := $(VENV)/.installed-core
STAMP := $(VENV)/.installed

.PHONY: demo demo-priors test test-all bench lint setup clean

$(CORE): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -e .
	touch $(CORE)

$(STAMP): $(CORE) pyproject.toml
	$(PY) -m pip install --quiet -e '.[test,bench,export,tensorboard]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(CORE)
	$(PY) -m pppkit.apps.demo

test: $(STAMP)
	$(PY) -m pytest -q

test-all: $(STAMP)
	$(PY) -m pytest -q -m ''

lint: $(STAMP)
	$(PY) -m ruff check pppkit tests benchmarks examples
	$(PY) -m ruff format --check pppkit tests benchmarks examples

# these read what a user made first: trained checkpoints (ransac_params, map_oracle) or a rendered dataset (patch_pnp_head)
BENCH_WITH_INPUTS := benchmarks/ransac_params.py benchmarks/map_oracle.py benchmarks/patch_pnp_head.py

bench: $(STAMP)
	for b in $(filter-out $(BENCH_WITH_INPUTS),$(wildcard benchmarks/*.py)); do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) outputs multirun .pytest_cache

demo-priors: $(CORE)
	$(PY) examples/priors_demo.py
