# The two set-up commands of the README: `make run` and `make test`. Both create .venv when missing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= results/latest

.PHONY: run test soak bench surfaces figures clean venv

# Editable installs copy the ament layout and params/ into the venv (setup.py), so a change there reinstalls.
$(STAMP): pyproject.toml setup.py $(wildcard ament/*/package.xml ament/*/lib/* ament/resource_index/packages/* params/*.yaml params/scenarios/*.yaml params/grasps/*.yaml)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	$(BIN)/python -c "from dualarm_engine.inprocess import warm_up; print(f'compiled core ready ({warm_up():.0f} s)')"
	touch $(STAMP)

venv: $(STAMP)

# The main job: the paper scenario through the ROS graph (separate processes, lockstep) for both
# controllers on every plant model (paper, closed_chain, mujoco), and on closed_chain and mujoco
# each also with grip-force control (runs pd_grip, pi_pd_grip; the paper model prescribes its
# forces), recorded (MCAP bags) and reported (figures, an animation per run), then the control
# surfaces. $(OUT) is overwritten on purpose (--overwrite: an earlier run there is cleared first;
# a run directory is otherwise never reused).
run: $(STAMP)
	$(BIN)/dualarm-run --engine ros --controller both --plant all --grip both --out $(OUT) --overwrite
	$(BIN)/dualarm-fuzzy-surface --out $(OUT)/surfaces

test: $(STAMP)
	$(BIN)/python -m pytest -q

# The long fault-injection cases (every garbage mode, separate and composed), then the memory
# benchmark: 10 min of sim time per mode at dt = 1 ms, RSS growth of every process after the first minute
# (not a test; writes results/soak/soak.json).
soak: $(STAMP)
	$(BIN)/python -m pytest -q -m soak
	$(BIN)/python -m tools.soak --t-end 600 --scenario paper_1khz --out results/soak

surfaces: $(STAMP)
	$(BIN)/dualarm-fuzzy-surface --out $(OUT)/surfaces

# The PNGs embedded in the README (docs/figures/): from a default in-process run (bit-identical to
# the lockstep ROS run, tests/test_ros_graph.py), so they can be regenerated in seconds.
figures: $(STAMP)
	$(BIN)/dualarm-run --engine inprocess --controller both --plant all --out results/figures --overwrite --no-progress
	$(BIN)/python -m tools.readme_figures results/figures docs/figures

# Wall time of the 4 s paper scenario per engine (results/bench/bench.json); the in-process engine
# against today's pure-Python one and the sweep's throughput (bench_engine.json). Not tests.
bench: $(STAMP)
	$(BIN)/python -m tools.bench --out results/bench
	$(BIN)/python -m tools.bench_engine --out results/bench

clean:
	rm -rf $(VENV) build *.egg-info
