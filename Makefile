# hatraj: `make repro` runs the pipeline, `make test` runs the tests (both create .venv).
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.hatraj-installed
TORCH_CPU := torch==2.13.0

.PHONY: install repro test lint ui bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	@# keep an existing torch (e.g. a CUDA build); otherwise take the CPU wheel
	$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install -q $(TORCH_CPU)
	$(PY) -m pip install -q -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

repro: $(STAMP)
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(VENV)/bin/dvc repro
	@test ! -f reports/tables.md || cat reports/tables.md

test: $(STAMP)
	$(VENV)/bin/ruff check src tests pipeline benchmarks
	$(PY) -m pytest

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
