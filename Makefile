# Two commands on a fresh machine: `make demo` and `make test`. Both bootstrap first.
SHELL := /bin/bash
VENV  ?= .venv
BIN   := $(VENV)/bin
STAMP := $(VENV)/.bootstrapped

.PHONY: setup demo test check lint format typecheck layering unit hil lock clean

$(STAMP): pyproject.toml requirements.lock scripts/bootstrap.sh
	bash scripts/bootstrap.sh $(VENV)
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(BIN)/cell demo

test: setup
	bash scripts/check.sh $(VENV)

lint: setup
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

format: setup
	$(BIN)/ruff format . && $(BIN)/ruff check --fix .

typecheck: setup
	$(BIN)/mypy

layering: setup
	$(BIN)/lint-imports

unit: setup
	$(BIN)/pytest tests

hil: setup
	$(BIN)/pytest hil_tests

lock: setup
	{ echo "# Exact versions installed by scripts/bootstrap.sh (pip freeze of a working .venv). Update with: make lock"; \
	  $(BIN)/pip freeze --exclude-editable | grep -v '^-e '; } > requirements.lock

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
