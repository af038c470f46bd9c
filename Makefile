# Set-up and entry points. Every target creates the virtual environment and installs what is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench clean-venv

$(STAMP): pyproject.toml
	@# system packages: libusb-1.0 for open3d; chromium to check the HTML report in the tests
	@if [ "$$(id -u)" = 0 ] && { ! ldconfig -p | grep -q libusb-1.0 || ! command -v chromium >/dev/null; }; then \
	  apt-get update -q && apt-get install -y -q libusb-1.0-0 chromium; fi
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test,bench]'
	touch $(STAMP)

# The main job on the bundled sample dive; grows with every step auvpost gains.
demo: $(STAMP)
	$(BIN)/auvpost info sample_data/manifold
	$(BIN)/auvpost run pipelines/inspection.yaml sample_data/manifold --out out/sample

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_ingest.py
	$(BIN)/python benchmarks/bench_map.py
	$(BIN)/python benchmarks/bench_reference.py
	$(BIN)/python benchmarks/bench_nbv.py
	$(BIN)/python benchmarks/bench_reconstruct.py

clean-venv:
	rm -rf $(VENV)
