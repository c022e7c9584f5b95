# murk: `make run` flies the main job on the embedded simulator, `make test` runs the test suite.
# Both create .venv on a fresh machine: torch's CPU build first (so nothing pulls a CUDA build), then the project
# with its test tools, Ray (the sweep tests run a real Ray cluster on loopback), the learning extra (torch, gymnasium)
# pyserial and the live view's Foxglove SDK: every test dependency (pyproject.toml's extras).
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.murk-installed

.PHONY: run test test-fast lint bench clean

$(STAMP): pyproject.toml setup.py
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[test,ray,learning,serial,live]'
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/murk run missions/rings.yaml --speedup 10

# the deterministic tests on both cores (pytest-xdist), then the timing and load tests alone (tests/conftest.py)
test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -m "not serial" -n 2 --dist loadfile
	$(PY) -m pytest -m serial

# the edit-test loop: no slow and no serial tests
test-fast: $(STAMP)
	$(PY) -m pytest -m "not slow and not serial" -n 2 --dist loadfile

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	for b in benchmarks/*.py; do $(PY) $$b; done

clean:
	rm -rf $(VENV) build *.egg-info
