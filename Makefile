# dlcc: make install | make test | make test-all | make run | make bench
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test test-all run demo bench lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports --no-cache --no-logo

# Two processes (pytest-xdist), whole test files kept together (their module fixtures start a
# service or solve a job once). `make test`: the fast suite, every test not marked `full`;
# `make test-all` (what CI runs): everything, the soak, fuzzing, studies flows and every arm too.
XDIST := -n 2 --dist loadfile

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest $(XDIST) -m "not full" $(PYTEST_ARGS)

test-all: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest $(XDIST) $(PYTEST_ARGS)

# Solve the seed example once (prints the verified summary), then serve the API, the pages and
# two workers on 127.0.0.1:$(PORT) (`make run PORT=8001`, or DLCC_PORT; migrations are applied by
# `dlcc serve`).
PORT ?= $(or $(DLCC_PORT),8000)

run: $(STAMP)
	$(BIN)/dlcc solve examples/seed-harmonic.json
	$(BIN)/dlcc serve --host 127.0.0.1 --port $(PORT) --workers 2

demo: $(STAMP)
	$(BIN)/dlcc solve examples/seed-harmonic.json

bench: $(STAMP)
	$(BIN)/python bench/solve_seed.py
	$(BIN)/python bench/paper_table.py

clean:
	rm -rf $(VENV) .pytest_cache
