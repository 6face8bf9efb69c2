# Pad-AI: set up, test and run. Every target first brings the workspace up to date (make setup
# skips whatever has not changed), then works inside the venv + colcon environment.
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c

# In the environment of scripts/env.sh: venv, ROS wheels, built colcon workspace.
IN_ENV := source scripts/env.sh &&
# Extra arguments for pytest, e.g. make test PYTEST_ARGS='-k msgs -x'.
PYTEST_ARGS ?=

.PHONY: setup lint test test-fast demo bench baselines baselines-v1 engines variants all-scenarios gate ablations train-30min clean distclean

# EXTRAS=rllib also installs the optional Ray RLlib engine (requirements-rllib.lock); CI does.
EXTRAS ?=
setup:
	EXTRAS='$(EXTRAS)' scripts/setup.sh

# ruff with the project's settings (pyproject.toml): 99 columns, single quotes, pyflakes.
lint: setup
	$(IN_ENV) ruff check .

# The whole suite (what CI runs), after the lint. A private DDS domain per run and discovery on
# localhost only, so parallel runs (and other ROS users of the network) never see each other's
# topics.
# Then each colcon package's own tests (padai_*/test/), as a ROS user runs them.
test: lint
	$(IN_ENV) ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
	  scripts/with_ros_domain.sh python -m pytest tests $(PYTEST_ARGS)
	$(IN_ENV) colcon test --return-code-on-test-failure --event-handlers console_cohesion- \
	  && $(IN_ENV) colcon test-result --verbose

# The core unit tier: no ROS, nothing marked slow; a couple of minutes.
test-fast: setup
	$(IN_ENV) python -m pytest tests/core -m 'not slow' $(PYTEST_ARGS)

# The ROS 2 stack (four node processes, lockstep) on each scenario with the best planner there
# is: Pad-AI with the shipped policy (models/<scenario>/policy.pt). Per scenario: the results
# table, out/demo/<scenario>.json and a Rerun recording out/demo/<scenario>.rrd (open it with
# `rerun out/demo/crossroad.rrd`). DEMO_EPISODES per scenario, modes cycled, seeds from 1000.
DEMO_EPISODES ?= 4
demo: setup
	$(IN_ENV) mkdir -p out/demo && for s in overtake t_intersection crossroad; do \
	  padai stack up --scenario $$s --planner padai --episodes $(DEMO_EPISODES) --seed 1000 \
	    --rerun save out/demo/$$s.rrd --json out/demo/$$s.json || exit 1; \
	done

# Simulator, visibility, planner, evaluation and ROS stack timings, pinned to one core; options:
# `padai bench --help`.
bench: setup
	$(IN_ENV) padai bench

# The benchmark's table in the README (benchmark v2, the shipped scenario files): 100 episodes
# per scenario and planner, seeds 1000-1099 (never used for training or tuning), then the
# paper-style table. `padai` runs the shipped policy of each scenario (models/S/policy.pt);
# soap_fast plans as soap does (tests/core/test_soap_fast.py) and takes ~1 h on the overtake.
BASELINE_PLANNERS ?= constant_speed emp rsa oracle_emp padai soap_fast
BASELINE_WORKERS ?= 2
BASELINE_DIR ?= results/baselines
baselines: setup
	$(IN_ENV) mkdir -p $(BASELINE_DIR) && for s in overtake t_intersection crossroad; do \
	  for p in $(BASELINE_PLANNERS); do \
	    ckpt=$$([ $$p != padai ] || echo "--checkpoint models/$$s/policy.pt"); \
	    padai eval --scenario $$s --planner $$p $$ckpt --episodes 100 --seed 1000 \
	      --workers $(BASELINE_WORKERS) --json $(BASELINE_DIR)/$$s-$$p.json || exit 1; \
	  done; done; \
	padai report $(BASELINE_DIR)/*.json -o $(BASELINE_DIR)/report

# Robustness beyond the three files (docs/variants.md): the scenario variants of
# src/padai/world/scenarios/variants/ (scripts/make_variants.py writes them; training never sees
# them), 40 episodes per variant and planner from seed 1000, Pad-AI with the shipped policy of
# the variant's base scenario; then the table and Pad-AI's figures (docs/img/variants). soap_fast
# takes 20-60 min per overtake variant on 2 cores, the rest about 15 min.
VARIANT_PLANNERS ?= constant_speed emp rsa soap_fast padai
VARIANT_EPISODES ?= 40
VARIANT_DIR ?= results/variants
# Issue 18's learning-equivalence check: the local engine and RLlib (2 env runners) train the
# crossroad from scratch with the same configuration and budget (ENGINE_STEPS), then the last
# checkpoint of each is evaluated on validation seeds 2000-2049; the table compares them. Needs
# the optional extra (make setup EXTRAS=rllib). About 20 min on a 2-core machine.
ENGINE_STEPS ?= 20480
ENGINE_DIR ?= results/engines
engines: setup
	$(IN_ENV) mkdir -p $(ENGINE_DIR) && for e in local rllib; do \
	  opts=$$([ $$e = local ] || echo "--num-env-runners 2"); \
	  padai train --engine $$e $$opts --scenario crossroad --total-steps $(ENGINE_STEPS) \
	    --seed 1 --eval-every 4096 --no-tensorboard --log-every 60 --out runs/eq_$$e \
	    --overwrite || exit 1; \
	  padai eval --scenario crossroad --planner padai --checkpoint runs/eq_$$e/last.pt \
	    --episodes 50 --seed 2000 --workers 2 --json $(ENGINE_DIR)/$$e.json || exit 1; \
	done; \
	python scripts/engines_table.py --runs runs/eq_local runs/eq_rllib \
	  --evals $(ENGINE_DIR)/local.json $(ENGINE_DIR)/rllib.json -o $(ENGINE_DIR)/table.md

variants: setup
	$(IN_ENV) mkdir -p $(VARIANT_DIR) && for f in src/padai/world/scenarios/variants/*.yaml; do \
	  v=$$(basename $$f .yaml); \
	  case $$v in overtake_*) b=overtake;; t_intersection_*) b=t_intersection;; *) b=crossroad;; esac; \
	  for p in $(VARIANT_PLANNERS); do \
	    ckpt=$$([ $$p != padai ] || echo "--checkpoint models/$$b/policy.pt"); \
	    padai eval --scenario variants/$$v --planner $$p $$ckpt --episodes $(VARIANT_EPISODES) \
	      --seed 1000 --workers $(BASELINE_WORKERS) --json $(VARIANT_DIR)/$$v-$$p.json || exit 1; \
	  done; done; \
	padai report $(VARIANT_DIR)/*.json --figures 0 -o $(VARIANT_DIR)/report && \
	padai report $(VARIANT_DIR)/*-padai.json -o docs/img/variants && \
	python scripts/variants_table.py -o $(VARIANT_DIR)/table.md

# The distilled all-scenario policy (models/all_scenarios/TRAINING.md): its test ranges and the
# scenario variants -> results/all_scenarios/. The policy itself: `padai distill` as written there.
ALL_DIR ?= results/all_scenarios
all-scenarios: setup
	$(IN_ENV) mkdir -p $(ALL_DIR)/seeds_1000 $(ALL_DIR)/seeds_5000 $(ALL_DIR)/variants && \
	ckpt=models/all_scenarios/policy.pt; \
	for s in overtake t_intersection crossroad; do for seed in 1000 5000; do \
	  padai eval --scenario $$s --planner padai --checkpoint $$ckpt --episodes 100 --seed $$seed \
	    --workers $(BASELINE_WORKERS) --json $(ALL_DIR)/seeds_$$seed/$$s-padai.json || exit 1; \
	done; done; \
	for f in src/padai/world/scenarios/variants/*.yaml; do v=$$(basename $$f .yaml); \
	  padai eval --scenario variants/$$v --planner padai --checkpoint $$ckpt \
	    --episodes $(VARIANT_EPISODES) --seed 1000 --workers $(BASELINE_WORKERS) \
	    --json $(ALL_DIR)/variants/$$v-padai.json || exit 1; \
	done

# The safety gate's table (docs/safety_gate.md): EMP and constant speed behind the gate
# in-process (padai eval --gate), and the outside example planner (examples/lane_follower.py)
# raw and gated through the ROS stack (scripts/score_outside.sh), 100 episodes per scenario on
# seeds 1000-1099; then the table beside the raw EMP and constant-speed results of `make
# baselines`, and the figures of docs/safety_gate.md. About an hour on two cores.
GATE_DIR ?= results/gate
gate: setup
	$(IN_ENV) mkdir -p $(GATE_DIR) && for s in overtake t_intersection crossroad; do \
	  for p in constant_speed emp; do \
	    padai eval --scenario $$s --planner $$p --gate --episodes 100 --seed 1000 \
	      --workers $(BASELINE_WORKERS) --json $(GATE_DIR)/$$s-$$p-gated.json || exit 1; \
	  done; \
	  for g in '' --gate; do \
	    scripts/score_outside.sh examples/lane_follower.py lane_follower $$s \
	      $(GATE_DIR)/$$s-lane_follower$${g:+-gated}.json --episodes 100 --seed 1000 $$g \
	      || exit 1; \
	  done; done; \
	padai report $(BASELINE_DIR)/*-constant_speed.json $(BASELINE_DIR)/*-emp.json \
	  $(GATE_DIR)/*-constant_speed-gated.json $(GATE_DIR)/*-emp-gated.json \
	  $(GATE_DIR)/*-lane_follower.json $(GATE_DIR)/*-lane_follower-gated.json --runs \
	  -o $(GATE_DIR)/report && \
	padai report $(BASELINE_DIR)/t_intersection-constant_speed.json \
	  $(GATE_DIR)/t_intersection-constant_speed-gated.json --runs 1 -o docs/img/gate/saved && \
	padai report $(GATE_DIR)/t_intersection-emp-gated.json --runs --trigger-figures \
	  -o docs/img/gate/too_late && \
	padai report $(BASELINE_DIR)/overtake-emp.json $(GATE_DIR)/overtake-emp-gated.json \
	  --runs 5 -o docs/img/gate/overtake

# The paper's ablation study (docs/ablations.md, `padai ablate --help`): eight variants trained
# from scratch on ABLATION_BUDGET environment steps each, three seeds, ABLATION_JOBS runs at a
# time, each final policy evaluated on 100 episodes from seed 1000; into results/ablations/
# (runs in runs/ablations/, resumable). 8192 steps: about 1 h on the 2-core development machine.
ABLATION_BUDGET ?= 8192
ABLATION_JOBS ?= 2
ablations: setup
	$(IN_ENV) padai ablate --budget $(ABLATION_BUDGET) --jobs $(ABLATION_JOBS)

# Issue 13's 30-minute target (docs/training_speed.md): the T-intersection trained from scratch
# for TRAIN30_STEPS steps (about 30 min of wall time with the machine to itself, 2 cores),
# then its last checkpoint on validation seeds 2000-2099 and on the test seeds 1000-1099;
# the evaluations, the curve and the run's settings into results/train_30min/.
TRAIN30_STEPS ?= 110000
TRAIN30_DIR ?= results/train_30min
train-30min: setup
	$(IN_ENV) mkdir -p $(TRAIN30_DIR) && t0=$$(date +%s) && \
	  padai train --scenario t_intersection --total-steps $(TRAIN30_STEPS) --out runs/t_30min \
	    --overwrite --num-envs 2 --seed 51 --update-epochs 4 --eval-every 10000 \
	    --eval-episodes 20 --curriculum-start-bias 0.5 --curriculum-episodes 300 \
	    --no-tensorboard --threads 2 --time-cost 0.1 --log-every 60 && \
	echo "$$(( $$(date +%s) - t0 )) s of wall time" > $(TRAIN30_DIR)/wall_time.txt && \
	cp runs/t_30min/training_curve.png runs/t_30min/config.json runs/t_30min/scalars.csv \
	  $(TRAIN30_DIR)/ && \
	for seed in 2000 1000; do \
	  padai eval --scenario t_intersection --planner padai --checkpoint runs/t_30min/last.pt \
	    --episodes 100 --seed $$seed --workers 2 --json $(TRAIN30_DIR)/seeds_$$seed.json || exit 1; \
	done

# Benchmark v1 (src/padai/world/scenarios/v1/: hidden agents timed at reset), kept so that its
# recorded results (results/v1/) reproduce: `padai reproduce results/v1/baselines/*.json`.
baselines-v1: setup
	$(IN_ENV) for s in overtake t_intersection crossroad; do \
	  for p in constant_speed emp rsa; do \
	    padai eval --scenario v1/$$s --planner $$p --episodes 100 --seed 1000 \
	      --workers $(BASELINE_WORKERS) --json results/v1/baselines/$$s-$$p.json || exit 1; \
	  done; done; \
	padai report results/v1/baselines/*.json -o results/v1/baselines/report

# Build outputs and caches; keeps .venv, which takes a minute to make again.
clean:
	rm -rf build install log .pytest_cache .hypothesis
	find tests padai_msgs padai_sim padai_planner padai_bringup -name __pycache__ -type d \
	  -prune -exec rm -rf {} +

# Everything make setup made, the venv included.
distclean: clean
	rm -rf .venv
