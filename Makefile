# Two commands for a newcomer: `make demo` (set up + run the inspector on built-in demo data) and
# `make test` (set up + run the whole test suite). Each creates .venv and installs what it needs.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-$(shell cat pyproject.toml | cksum | cut -d' ' -f1)

.PHONY: setup demo test check lint typecheck format browser-deps bench docs clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	rm -f $(VENV)/.installed-* && touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(BIN)/graspbench demo

# Debian chromium for the real-browser tests (never `playwright install`). Skipped when present.
browser-deps:
	@command -v chromium >/dev/null 2>&1 || (apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium chromium-driver)

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# pyright over graspbench_core/ and app/ (settings: [tool.pyright] in pyproject.toml).
typecheck: setup
	$(BIN)/pyright

format: setup
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# The whole suite on both cores (the real-browser tests in one worker group), slowest listed,
# its wall time printed at the end.
test: setup browser-deps lint typecheck
	@start=$$(date +%s); \
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup --durations=20; rc=$$?; \
	echo "whole suite: $$(( $$(date +%s) - start )) s"; exit $$rc

# The fast tier, for the working loop: everything but real browsers and slow tests.
check: setup lint typecheck
	$(BIN)/python -m pytest -q -n 2 -m "not browser and not slow" --durations=10

# The experiment file's reference page, generated from graspbench_core/config_reference.py.
docs: setup
	$(BIN)/graspbench config --reference > docs/config.md

bench: setup
	for b in benchmarks/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache
