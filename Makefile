# `make demo` runs the default episode; `make test` runs the tests. Each
# creates .venv and installs the project into it when it is missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench memory clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/tbas run --out out/demo

# Two workers: the episodes in the suite are CPU-bound, one per core. The
# replay's tests look at it in Debian's chromium: installed here when it
# is missing and this is a root Debian shell; otherwise they fail saying
# how to install it.
test: $(STAMP)
	@command -v chromium >/dev/null || { [ "$$(id -u)" = 0 ] \
	  && command -v apt-get >/dev/null && apt-get update -qq \
	  && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium \
	  >/dev/null; } || echo "make test: no chromium (apt-get install chromium)"
	$(BIN)/python -m pytest -q -n 2

# The default associative memory, with the README's command; commit it
# (benchmarks/memory_reproduced.py checks that it is reproduced).
memory: $(STAMP)
	$(BIN)/tbas learn --tool T --pokes 24 --out models/memory/default_memory.json

lint: $(STAMP)
	$(BIN)/ruff check tbas_drake tests benchmarks examples

clean:
	rm -rf $(VENV) out build *.egg-info
