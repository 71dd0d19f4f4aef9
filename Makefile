# taichi-insect: the two commands a new user needs.
#   make demo   set up .venv if missing, then run the main job on a built-in default
#   make test   set up .venv if missing, then run the test suite (CPU backend)
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
export TI_SKIP_VERSION_CHECK := ON
# Taichi's compiled kernels: the package's default cache, $XDG_CACHE_HOME/taichi_insect (else
# ~/.cache/taichi_insect), kept across checkouts (keyed by kernel source and Taichi version), so
# that only a machine's first run compiles them; set TI_OFFLINE_CACHE_FILE_PATH to move it.
export MPLBACKEND := Agg

.PHONY: demo test bench lint fuzz clean clean-cache setup

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m taichi_insect demo --out out/demo

# the suite runs in TEST_WORKERS processes (pytest-xdist), a test file per worker at a time
# (--dist loadfile: a file's module-scoped fixtures and ordered tests stay together); 2 suits a
# 2-core CPU (Taichi's CPU kernels are multithreaded too); TEST_WORKERS=0 runs it in one process
TEST_WORKERS ?= 2

test: $(STAMP)
	$(PY) -m pytest -q -ra -n $(TEST_WORKERS) --dist loadfile

fuzz: $(STAMP)
	TAICHI_INSECT_FUZZ=long $(PY) -m pytest -q -p no:cacheprovider tests/test_fuzz.py
	cat out/fuzz/fuzz_report.md

bench: $(STAMP)
	$(PY) -m taichi_insect bench physics --json

lint: $(STAMP)
	$(PY) -m ruff check taichi_insect tests tools

clean:
	rm -rf out .cache .pytest_cache

clean-cache:
	rm -rf "$$($(PY) -c 'from taichi_insect.backend import default_cache_dir; print(default_cache_dir())')"
