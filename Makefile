# hatraj: `make repro` runs the pipeline, `make test` runs the tests (both create .venv).
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.hatraj-installed
TORCH_CPU := torch==2.13.0
LOCK := requirements.lock

.PHONY: install repro test lint ui bench clean lock

$(STAMP): pyproject.toml $(LOCK)
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	@# keep an existing torch (e.g. a CUDA build); otherwise take the CPU wheel
	$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install -q $(TORCH_CPU)
	@# every other package at the version of the lock (pip constraints: exact pins)
	$(PY) -m pip install -q -c $(LOCK) -e ".[dev,ray]"
	touch $(STAMP)

# Refresh the lock: resolve pyproject.toml (with the dev and ray extras) in a fresh venv.
lock:
	rm -rf build/lock-venv
	python3 -m venv build/lock-venv
	build/lock-venv/bin/python -m pip install -q --upgrade pip
	build/lock-venv/bin/python -m pip install -q $(TORCH_CPU)
	build/lock-venv/bin/python -m pip install -q -e ".[dev,ray]"
	{ echo "# pip constraints for 'make install', written by 'make lock' (do not edit):"; \
	  echo "# every package pyproject.toml resolves to, torch excepted (the Makefile pins it)"; \
	  build/lock-venv/bin/python -m pip freeze --exclude-editable \
	    | grep -v -i -E '^(torch|hatraj)=='; } > $(LOCK).tmp
	mv $(LOCK).tmp $(LOCK)
	rm -rf build/lock-venv

install: $(STAMP)

repro: $(STAMP)
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(VENV)/bin/dvc repro
	@test ! -f reports/tables.md || cat reports/tables.md

test: $(STAMP)
	$(VENV)/bin/ruff check src tests pipeline benchmarks
	$(PY) -m pytest -n auto --dist worksteal

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests pipeline benchmarks
	$(VENV)/bin/ruff format --check src tests pipeline benchmarks

ui: $(STAMP)
	$(VENV)/bin/mlflow ui --backend-store-uri "$${MLFLOW_TRACKING_URI:-sqlite:///mlflow.db}" \
		--host 127.0.0.1 --port 5000

bench: $(STAMP)
	$(PY) benchmarks/bench_collision.py
	$(PY) benchmarks/bench_generate.py

clean:
	rm -rf data models reports/*.json reports/*.md reports/*.parquet reports/*.png
