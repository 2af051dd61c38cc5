# The README's two commands are `make train` and `make test`; both install what they need first.
# TORCH selects the torch build: the default pins the CPU wheel these machines carry; for CUDA use
# e.g. `make train TORCH=torch` (see README, "CPU or CUDA torch").
PYTHON ?= python3
VENV ?= .venv
TORCH ?= torch==2.13.0
PY := $(VENV)/bin/python
STAMP := $(VENV)/.kkgym-installed

.PHONY: install train test bench lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check "$(TORCH)" -e ".[train,render,dev,scale]"
	@touch $(STAMP)

install: $(STAMP)

train: $(STAMP)
	$(PY) train.py

test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadfile

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

lint: $(STAMP)
	$(PY) -m ruff check kkgym agents tests train.py benchmarks scripts
	$(PY) -m mypy kkgym

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
