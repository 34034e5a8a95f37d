# `make test` and `make demo` create .venv on first use. torch comes pinned first (requirements.txt): the
# project's machines carry a local CPU build of torch 2.13.0; an unpinned torch would pull CUDA wheels.
# Everything else comes from pyproject.toml: the geometry library's four dependencies, and the extras
# stnet (the tracker), test and docs.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test test-slow demo bench lint docs clean

$(STAMP): requirements.txt pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -r requirements.txt
	$(BIN)/pip install -q -e ".[stnet,test,docs]"
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy avgeom tests/types_contract.py
	$(MAKE) docs
	HYPOTHESIS_PROFILE=ci $(BIN)/python -m pytest -q -m "not slow"

test-slow: $(STAMP)
	HYPOTHESIS_PROFILE=thorough $(BIN)/python -m pytest -q -m slow

demo: $(STAMP)
	$(BIN)/python -m stnet demo

bench: $(STAMP)
	for f in benchmarks/bench_*.py; do $(BIN)/python -m benchmarks.$$(basename $$f .py) || exit 1; done

# The API reference of avgeom, from its docstrings, in build/docs (ignored by git); a warning fails it.
docs: $(STAMP)
	$(BIN)/python -W error -m pdoc avgeom '!avgeom.calib' --docformat markdown -o build/docs

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info
