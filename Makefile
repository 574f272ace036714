# Quick start: `make demo` and `make test` on a fresh machine.
# Each target creates .venv when it is missing and installs what it needs.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= out/demo

.PHONY: demo test bench clean venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# One stamp per extra, rebuilt when pyproject.toml changes.
$(VENV)/.stamp-%: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[$*]"
	@touch $@

venv: $(VENV)/.stamp-all

demo: $(VENV)/.stamp-all
	MPLBACKEND=Agg $(BIN)/thermaltrack demo --out $(OUT)

test: $(VENV)/.stamp-test
	MPLBACKEND=Agg $(BIN)/python -m pytest -n 2 -q

bench: $(VENV)/.stamp-bench
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) out build src/*.egg-info
