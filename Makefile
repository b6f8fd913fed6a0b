# omr-rt: every target bootstraps .venv from nothing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-vcan bench soak mutate clean venv vcan tools

$(STAMP): pyproject.toml
	@$(PYTHON) -m venv --help >/dev/null 2>&1 && $(PYTHON) -c 'import ensurepip' 2>/dev/null || \
	  (apt-get update -qq && apt-get install -y -qq python3-venv)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	@touch $(STAMP)

venv: $(STAMP)

# programs the tests drive as a person would: tmux (the terminal tests); Foxglove's own MCAP
# reader and CDR decoder (node; tests/foxglove, pinned in its package.json)
tools:
	@command -v tmux >/dev/null 2>&1 || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq tmux)
	@command -v npm >/dev/null 2>&1 || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nodejs npm)
	@test -d tests/foxglove/node_modules/@mcap/core || (cd tests/foxglove && npm install --no-audit --no-fund --silent)

demo: $(STAMP)
	$(BIN)/omr-rt demo

test: $(STAMP) tools
	$(BIN)/python -m pytest -q -m "not slow"

test-vcan: $(STAMP)
	scripts/test-vcan.sh

bench: $(STAMP)
	$(BIN)/python -m bench

soak: $(STAMP) tools
	$(BIN)/python -m pytest -q -m slow

mutate: $(STAMP)
	scripts/mutate.sh

vcan:
	scripts/vcan.sh vcan0

clean:
	rm -rf $(VENV) build *.egg-info mutants
