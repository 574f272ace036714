# Quick start: `make demo` and `make test` on a fresh machine.
# Each target creates .venv when it is missing and installs what it needs.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= out/demo

.PHONY: demo test bench clean venv vendor-js

# pip --quiet says nothing for minutes on a first install: tools/heartbeat.py prints a line
# every 5 s on a terminal (nothing in a pipe)
$(BIN)/python:
	$(PYTHON) tools/heartbeat.py "make: still creating $(VENV)" $(PYTHON) -m venv $(VENV)
	$(BIN)/python tools/heartbeat.py "make: still upgrading pip" $(BIN)/python -m pip install --quiet --upgrade pip

# One stamp per extra, rebuilt when pyproject.toml changes.
# Then the kernels a single recorded flight runs, compiled ahead of time so that
# `thermaltrack track` starts without numba (estimation/kernel_aot.py; a no-op when built,
# and where it cannot be built, no C compiler, the JIT stays the path: hence the -), and the
# dataclasses' compiled methods beside the .pyc files (thermaltrack/_dataclass_code.py).
$(VENV)/.stamp-%: pyproject.toml | $(BIN)/python
	@echo "make: installing thermaltrack[$*] and its dependencies into $(VENV) (the first time: minutes)"
	$(BIN)/python tools/heartbeat.py "make: still installing thermaltrack[$*]" $(BIN)/python -m pip install --quiet -e ".[$*]"
	-$(BIN)/python tools/heartbeat.py "make: still compiling the kernels" $(BIN)/python -m thermaltrack.estimation.kernel_aot
	-$(BIN)/python -m thermaltrack._compile_dataclasses
	@touch $@

venv: $(VENV)/.stamp-all

# the kernels built ahead of time again first: a no-op (0.1 s) while they match the sources;
# after a pull that changed a kernel the stamps stay, and a stale build would leave `track`
# and the map's workers on numba's JIT (and its tests failing)
demo: $(VENV)/.stamp-all
	-$(BIN)/python -m thermaltrack.estimation.kernel_aot
	MPLBACKEND=Agg $(BIN)/thermaltrack demo --out $(OUT)

test: $(VENV)/.stamp-test
	-$(BIN)/python -m thermaltrack.estimation.kernel_aot
	MPLBACKEND=Agg $(BIN)/python -m pytest -n 2 -q

# the one-filter kernel built ahead of time first (estimation/kernel_aot.py; the JIT stays
# the path when it cannot be built; after a change to the kernels the stamp is not
# rebuilt, so again here), then the filter and map rows, then `thermaltrack track`
bench: $(VENV)/.stamp-bench
	-$(BIN)/python -m thermaltrack.estimation.kernel_aot
	$(BIN)/python benchmarks/run.py --archive
	MPLBACKEND=Agg $(BIN)/python benchmarks/run.py --track

# Refresh the map's vendored JavaScript from the npm registry (versions pinned in
# package.json / package-lock.json); the copies ship inside the Python package.
VENDOR := src/thermaltrack/report/vendor
vendor-js:
	npm ci --no-audit --no-fund
	mkdir -p $(VENDOR)
	cp node_modules/leaflet/dist/leaflet.js node_modules/leaflet/dist/leaflet.css $(VENDOR)/
	cp node_modules/leaflet/LICENSE $(VENDOR)/LICENSE.leaflet
	cp node_modules/topojson-client/dist/topojson-client.min.js $(VENDOR)/
	cp node_modules/topojson-client/LICENSE $(VENDOR)/LICENSE.topojson-client
	cp node_modules/world-atlas/countries-50m.json $(VENDOR)/
	cp node_modules/world-atlas/LICENSE $(VENDOR)/LICENSE.world-atlas

clean:
	rm -rf $(VENV) out build src/*.egg-info
