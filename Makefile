# The two commands of the README: `make demo` (the main job on an embedded default) and `make test`.
# Both create .venv when it is missing and install what they need.  Users with a GPU pick their own torch:
#   make test TORCH_SPEC="torch --index-url https://download.pytorch.org/whl/cu124"
# or TORCH_SPEC= (empty) to keep whatever torch the environment already has.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
TORCH_SPEC ?= torch==2.13.0
STAMP := $(VENV)/.lanebench-installed
CLUSTER_STAMP := $(VENV)/.lanebench-cluster-installed

.PHONY: demo test lint bench bench-all clean

# The editable install is setuptools' "strict" mode: a link tree under build/ on sys.path, so Python started in the
# folder that *contains* a clone named lanebench still imports the package (the default import hook loses to that
# folder, which Python then imports as an empty namespace package).  lanebench/__init__.py sends submodule imports to
# the checkout itself, so Python started in the clone's root works and modules added later need no re-install.
# (setuptools reminds on every strict install not to delete build/; the filter keeps make's output quiet.)
EDITABLE := --config-settings editable_mode=strict
QUIET_STRICT := PYTHONWARNINGS="ignore:Editable installation"
$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check --upgrade pip
	$(if $(strip $(TORCH_SPEC)),$(PY) -m pip install --quiet --disable-pip-version-check $(TORCH_SPEC))
	$(QUIET_STRICT) $(PY) -m pip install --quiet --disable-pip-version-check $(EDITABLE) -e ".[dev,plot]"
	touch $(STAMP)

# The cluster backends (the dask and ray extras) for tests/test_cluster.py, which CI runs and never skips: make test
# installs them (about 25 s and 260 MB, most of it Ray), make demo does not need them.
$(CLUSTER_STAMP): $(STAMP)
	$(QUIET_STRICT) $(PY) -m pip install --quiet --disable-pip-version-check $(EDITABLE) -e ".[dev,plot,dask,ray]"
	touch $(CLUSTER_STAMP)

demo: $(STAMP)
	$(VENV)/bin/lanebench demo $(DEMO_ARGS)

test: $(STAMP) $(CLUSTER_STAMP)
	$(PY) -m pytest $(PYTEST_ARGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# the speed table of issue 12 (ms per item and the ratio to each original tool's recorded time), a few minutes
bench: $(STAMP)
	$(PY) benchmarks/bench_speed.py

# every benchmark script with its defaults (long: training, models, fuzzing)
bench-all: $(STAMP)
	for b in benchmarks/bench_*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
