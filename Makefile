# The two set-up commands of the README: `make run` and `make test`. Both create .venv when missing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= results/latest

.PHONY: run test bench surfaces clean venv

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(BIN)/dualarm-fuzzy-surface --out $(OUT)/surfaces

test: $(STAMP)
	$(BIN)/python -m pytest -q

surfaces: $(STAMP)
	$(BIN)/dualarm-fuzzy-surface --out $(OUT)/surfaces

clean:
	rm -rf $(VENV) build *.egg-info
