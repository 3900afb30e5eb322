# The two set-up commands of the README: `make run` and `make test`. Both create .venv when missing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= results/latest

.PHONY: run test bench surfaces figures clean venv

# Editable installs copy the ament layout and params/ into the venv (setup.py), so a change there reinstalls.
$(STAMP): pyproject.toml setup.py $(wildcard ament/*/package.xml ament/*/lib/* ament/resource_index/packages/* params/*.yaml params/scenarios/*.yaml)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

# The main job: control surfaces, then the paper scenario through the ROS graph (separate processes,
# lockstep) for both controllers on every plant model (paper, closed_chain, mujoco), recorded
# (MCAP bags) and reported; then the closed chain and mujoco with grip-force control off and on
# (in-process; at the 1 kHz tuning, which does not chatter: the grip loop cannot follow the paper
# factors' limit cycle at dt = 1 ms).
run: $(STAMP)
	$(BIN)/dualarm-fuzzy-surface --out $(OUT)/surfaces
	$(BIN)/dualarm-run --engine ros --controller both --plant all --out $(OUT)
	$(BIN)/dualarm-run --engine inprocess --scenario paper_1khz --controller pi_pd --plant closed_chain --grip both --out $(OUT)/grip/closed_chain
	$(BIN)/dualarm-run --engine inprocess --scenario paper_1khz --controller pi_pd --plant mujoco --grip both --out $(OUT)/grip/mujoco

test: $(STAMP)
	$(BIN)/python -m pytest -q

surfaces: $(STAMP)
	$(BIN)/dualarm-fuzzy-surface --out $(OUT)/surfaces

# The PNGs embedded in the README (docs/figures/): from a default in-process run (bit-identical to
# the lockstep ROS run, tests/test_ros_graph.py), so they can be regenerated in seconds.
figures: $(STAMP)
	$(BIN)/dualarm-run --engine inprocess --controller both --plant all --out results/figures --no-progress
	$(BIN)/python -m tools.readme_figures results/figures docs/figures

# Wall time of the 4 s paper scenario per engine (not a test; writes results/bench/bench.json).
bench: $(STAMP)
	$(BIN)/python -m tools.bench --out results/bench

clean:
	rm -rf $(VENV) build *.egg-info
