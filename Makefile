# mass-rl: `make demo` and `make test` set themselves up (a local .venv).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
PYTEST_ARGS ?=

.DEFAULT_GOAL := help
.PHONY: help install demo test lint format clean

help:
	@echo "make install  create .venv and install mass-rl with dev extras"
	@echo "make demo     expert on 5 val episodes, an episode and a map rendered, MassAgent (learned search) on 3 (outputs/demo)"
	@echo "make test     run the test suite"
	@echo "make lint     ruff check + ruff format --check"
	@echo "make format   ruff format + ruff check --fix"
	@echo "make clean    remove caches, build files and outputs/demo, outputs/hydra"

$(PY):
	$(PYTHON) -m venv $(VENV)

# Re-installs whenever pyproject.toml changes.
$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install -e ".[dev]"
	touch $@

install: $(STAMP)

demo: $(STAMP)
	$(PY) evaluate.py agent=expert split=val episodes=5 output_dir=outputs/demo
	$(PY) -m envs.show split=val scene=0 episode=3 out=outputs/demo/show
	$(PY) -m mass_rl.evaluation.show_map split=val scene=0 episode=0 out=outputs/demo/map
	$(PY) evaluate.py agent=mass perception=learned search=learned split=val episodes=3 figures=true output_dir=outputs/demo/mass

test: $(STAMP)
	$(PY) -m pytest $(PYTEST_ARGS)

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

format: $(STAMP)
	$(PY) -m ruff format .
	$(PY) -m ruff check --fix .

clean:
	rm -rf build dist *.egg-info .pytest_cache .ruff_cache outputs/demo outputs/hydra
	find . -path ./$(VENV) -prune -o -type d -name __pycache__ -print0 | xargs -0 rm -rf
