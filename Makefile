# Two commands for a newcomer: `make demo` (the main job) and `make test` (the whole suite).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
OUT    ?= demo-output

.PHONY: demo test test-fast lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/wheelchair-ppr demo --out $(OUT)

# pytest keeps the test modules it rewrote in __pycache__: where PYTHONDONTWRITEBYTECODE is set
# (it turns that off too), each test process rewrote them all again, about 3 s of its start.
test test-fast: export PYTHONDONTWRITEBYTECODE =

# pytest exits 5 when it collected no test: that fails here like any other non-zero status.
test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q -n 2 --dist loadgroup --durations=10

# the loop for developers: everything but the statistical acceptance tests (marked slow), the
# tests on a local Ray (marked ray: Ray's start and workers are seconds of CPU per test) and a
# few integration tests of several seconds whose subject a lighter one covers (marked heavy)
test-fast: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadgroup -m "not slow and not ray and not heavy"

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	$(PY) scripts/bench_grid.py

clean:
	rm -rf $(VENV) $(OUT) build *.egg-info
