# Set-up and entry points. Every target creates the virtual environment and installs what is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The exact versions the suite was last green with; pyproject.toml keeps the lower bounds for library users.
LOCK := requirements.lock

.PHONY: demo test bench accuracy lock clean-venv

# A new venv whenever the lock or pyproject.toml changes, installed from the lock only (pip, setuptools included),
# so that `pip freeze --all` equals the lock (tests/test_lock.py checks it).
$(STAMP): pyproject.toml $(LOCK)
	@# system packages: libusb-1.0 for open3d; chromium prints the PDF report and checks the HTML one in the tests;
	@# poppler-utils reads the PDF back in the tests
	@if [ "$$(id -u)" = 0 ] && { ! ldconfig -p | grep -q libusb-1.0 || ! command -v chromium >/dev/null || \
	  ! command -v pdftoppm >/dev/null; }; then apt-get update -q && apt-get install -y -q libusb-1.0-0 chromium poppler-utils; fi
	$(PY) -m venv --clear $(VENV)
	$(BIN)/pip install -q -c $(LOCK) pip setuptools
	$(BIN)/pip install -q --no-build-isolation -c $(LOCK) -e '.[test,bench]'
	touch $(STAMP)

# Upgrade the lock deliberately: the newest versions pyproject.toml allows, in a scratch venv; then `make test`
# installs them and must pass before the new lock is committed.
lock:
	$(PY) -m venv --clear .venv-lock
	.venv-lock/bin/pip install -q --upgrade pip setuptools
	.venv-lock/bin/pip install -q --no-build-isolation -e '.[test,bench]'
	.venv-lock/bin/pip freeze --all --exclude-editable > $(LOCK)
	rm -rf .venv-lock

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
	$(BIN)/python benchmarks/bench_folder.py
	$(BIN)/python benchmarks/bench_memory.py
	$(BIN)/python benchmarks/bench_report.py

# The held-out accuracy set: six simulated dives through map, reference and reconstruct → docs/accuracy.md (about
# an hour on 2 cores; the dives and workspaces stay in benchmarks/data/accuracy/)
accuracy: $(STAMP)
	$(BIN)/python benchmarks/accuracy.py

clean-venv:
	rm -rf $(VENV)
