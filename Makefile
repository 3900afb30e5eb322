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

# The main job, every plant model and grip-force control through the ROS graph (lockstep,
# recorded as MCAP bags, reported with figures and an animation per run):
# - the paper model as the design card draws it: seven node processes, one fuzzy controller per
#   joint, both controllers (PI+PD and PD-only);
# - closed_chain and mujoco with PI+PD, grip-force control off and on, composed in one process with
#   the controller manager (the same bits as the separate graph, docs/hardware.md);
# then the report of all three and the control surfaces. $(OUT) is overwritten on purpose
# (--overwrite: an earlier run there is cleared first; a run directory is otherwise never reused).
RUN := $(BIN)/dualarm-run --engine ros --overwrite --no-report
run: $(STAMP)
	$(RUN) --plant paper --controller both --out $(OUT)/paper
	$(RUN) --plant closed_chain --controller pi_pd --grip both --composed --controllers manager --out $(OUT)/closed_chain
	$(RUN) --plant mujoco --controller pi_pd --grip both --composed --controllers manager --out $(OUT)/mujoco
	$(BIN)/dualarm-report $(OUT)
	$(BIN)/dualarm-fuzzy-surface --out $(OUT)/surfaces

# The suite in two streams at once (tools/suite.py): the tests that assert on wall-clock behaviour
# one at a time at normal priority (marker wallclock, tests/conftest.py says which and why), and
# beside them every other test on two pytest-xdist workers at nice 19, so that those take only the
# CPU the wall-clock tests leave (each session's graphs on DDS domain ids of its own).
TEST_JOBS ?= 2
test: $(STAMP)
	$(BIN)/python -m tools.suite --jobs $(TEST_JOBS)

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
