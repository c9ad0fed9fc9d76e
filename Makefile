# pastel: `make demo` and `make test` do all set-up on a fresh machine.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.pastel-installed

.PHONY: demo test lint install system-deps bench clean

# torch first, exactly pinned: it resolves to the local CPU wheel; an open range
# would pull a multi-GB CUDA build (shared/notes/dependencies.md sec. 3).
$(STAMP): pyproject.toml requirements/torch.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet -r requirements/torch.txt
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP) system-deps

system-deps:
	@scripts/system-deps.sh

demo: install
	$(BIN)/pastel demo

test: install
	$(BIN)/python -m pytest -q

lint: install
	$(BIN)/ruff check pastel_core tasks flows bench tests

bench: install
	$(BIN)/pastel bench synth --json

clean:
	rm -rf .pastel .pytest_cache
