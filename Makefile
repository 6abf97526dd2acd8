# mjx_gripper. `make evolve` and `make test` work on a fresh clone: the first run creates .venv
# (Python 3.12) and installs the package with its dev extras; later runs reuse it.
#
#   make evolve                                  small CPU budget, medium sphere (about a minute)
#   make evolve OBJECT=box SIZE=large SEED=3     any object/size/seed
#   make evolve POPULATION=100 GENERATIONS=250               thesis scale, on a GPU
#   make evolve ARGS="--set ga.mutation_rate=0.2"            any other `mjx-gripper evolve` option
#   make evolve ARGS=--resume                    continue the run (its own budget; GENERATIONS=N
#                                                given here extends it)
#   make test                                    the core tests (under 4 minutes on 2 cores)
#   make test-all                                the slower tier: Warp, sharding, MJX inertness,
#                                                the notebook, long physics checks (.ci/run runs it)

OBJECT ?= sphere
SIZE ?= medium
SEED ?= 0
# A small budget: 50 hands x 20 generations of the medium sphere take about a minute with
# MuJoCo C on a 2-core CPU (README.md, "make evolve").
GENERATIONS ?= 20
POPULATION ?= 50
BACKEND ?= auto
ARGS ?=

VENV := .venv
# Python 3.12 (jax hangs on this machine's 3.11): PY312 if given, else python3.12 on PATH if it
# runs, else pyenv's. Evaluated only when .venv has to be made.
PY312 ?= $(shell for p in python3.12 $(HOME)/.pyenv/versions/3.12*/bin/python3.12 \
	/root/.pyenv/versions/3.12*/bin/python3.12; do \
	"$$p" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' >/dev/null 2>&1 \
	&& { echo "$$p"; break; }; done)

$(VENV)/.installed: pyproject.toml
	@if ! $(VENV)/bin/python -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' \
		2>/dev/null; then \
		py="$(PY312)"; \
		if [ -z "$$py" ] || ! "$$py" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' \
			2>/dev/null; then \
			echo "error: Python 3.12 not found (tried python3.12 and" \
				"~/.pyenv/versions/3.12*/bin/python3.12); install it or pass" \
				"PY312=/path/to/python3.12" >&2; \
			exit 1; \
		fi; \
		echo "creating $(VENV) with $$py"; \
		rm -rf $(VENV) && "$$py" -m venv $(VENV); \
	fi
	$(VENV)/bin/python -m pip install -e '.[dev]'
	@# An in-place upgrade from a one-package MuJoCo (3.x) to the split 4.x packages leaves
	@# mujoco-core's files deleted by the old package's uninstall: reinstall the three.
	@$(VENV)/bin/python -c 'import mujoco' 2>/dev/null || { \
		v=$$($(VENV)/bin/python -c 'from importlib.metadata import version as v; print(v("mujoco"))'); \
		echo "repairing MuJoCo $$v's split packages (mujoco, mujoco-core, mujoco-studio)"; \
		$(VENV)/bin/python -m pip install --force-reinstall --no-deps "mujoco==$$v" \
			"mujoco-core==$$v" "mujoco-studio==$$v"; }
	$(VENV)/bin/python -c 'import mujoco, mujoco.mjx'
	touch $@

# `make evolve ARGS=--resume` passes only the variables given on the command line (or in the
# environment): the resumed run keeps its own budget (its config.toml) unless asked for more,
# e.g. make evolve GENERATIONS=40 ARGS=--resume.
RESUMING = $(filter --resume,$(ARGS))
evolve_opt = $(if $(or $(filter-out file,$(origin $(1))),$(if $(RESUMING),,fresh)),--$(2) $($(1)))
EVOLVE_OPTS = $(call evolve_opt,OBJECT,object) $(call evolve_opt,SIZE,size) \
	$(call evolve_opt,SEED,seed) $(call evolve_opt,GENERATIONS,generations) \
	$(call evolve_opt,POPULATION,population) $(call evolve_opt,BACKEND,backend)

evolve: $(VENV)/.installed
	$(VENV)/bin/mjx-gripper evolve $(strip $(EVOLVE_OPTS)) $(ARGS)

test: $(VENV)/.installed
	JAX_PLATFORMS=cpu $(VENV)/bin/pytest -q

test-all: $(VENV)/.installed
	JAX_PLATFORMS=cpu $(VENV)/bin/pytest -q --all -m slow

.PHONY: evolve test test-all

# ---- judging evolved hands (robustness, sweeps, report, picture; README.md)
#   make robustness                              the five robustness scenarios and the grasp
#                                                tests (pull, shake) on the best hand
#                                                of RUN (default: make evolve's run directory)
#   make robustness RUN=runs/box-large/seed-3 TRIALS=20
#   make sweep                                   small grid: medium sphere + capsule x 2 seeds
#   make sweep SWEEP_OBJECTS="capsule cylinder box sphere" SWEEP_SIZES="small medium large" \
#        SEEDS=10 SWEEP_ARGS=--thesis                        the thesis's 120 hands, on a GPU
#   make sweep ENGINE=ray                        the same grid as Ray tasks (local Ray instance)
#   make report SWEEP=runs/sweep                 judge a sweep's hands: figures + report.md
#   make render RUN=runs/sphere-medium/seed-0    RUN/plots/hand.png (+ hand_filmstrip.png) and
#                                                hand.mp4, the grasp from lift-off through a
#                                                pull test (5 x the weight, down; a GIF where
#                                                no ffmpeg; on a CPU about 30 s more)
#   make render ARGS="--pull=+x --pull-level 10"  another pull; ARGS="--max-frames 4" a
#                                                short video; ARGS=--no-video pictures only
#   make print RUN=runs/sphere-medium/seed-0     RUN/print/: an STL per block piece, the palm,
#                                                the assembled hand (STL + PNG) and parts.csv
#                                                (needs the print extra: trimesh, manifold3d)
RUN ?= runs/$(OBJECT)-$(SIZE)/seed-$(SEED)
TRIALS ?= 100
SWEEP_OBJECTS ?= sphere capsule
SWEEP_SIZES ?= medium
SEEDS ?= 2
SWEEP ?= runs/sweep
SWEEP_ARGS ?=
# evolve the sweep in WORKERS processes, one per GPU of a multi-GPU machine
WORKERS ?= 1
# ENGINE=ray: one Ray task per group of runs (pip install -e '.[ray]'), on a local Ray instance,
# or on a running cluster with SWEEP_ARGS="--address auto" (README "Sweeps on a cluster (Ray)")
ENGINE ?= local

robustness: $(VENV)/.installed
	$(VENV)/bin/mjx-gripper robustness --run $(RUN) --trials $(TRIALS) $(ARGS)

sweep: $(VENV)/.installed
	$(VENV)/bin/mjx-gripper sweep --objects $(SWEEP_OBJECTS) --sizes $(SWEEP_SIZES) \
		--seeds $(SEEDS) --backend $(BACKEND) --out $(SWEEP) --engine $(ENGINE) \
		$(if $(filter ray,$(ENGINE)),,--workers $(WORKERS)) $(SWEEP_ARGS)

report: $(VENV)/.installed
	$(VENV)/bin/mjx-gripper report --sweep $(SWEEP)

render: $(VENV)/.installed
	$(VENV)/bin/mjx-gripper render --run $(RUN) $(ARGS)

print: $(VENV)/.installed
	$(VENV)/bin/mjx-gripper export --run $(RUN)

# make bench: MJX rollout speed per batch size (worlds) on JAX's default device (on an NVIDIA GPU
# with warp-lang: MuJoCo Warp, then MJX's JAX backend) and the MuJoCo C peer on every core; JSON
# in benchmarks/results/. On a GPU: make bench BENCH_ARGS="--batches 400,4000,16000,64000"; on a
# CPU keep it tiny, e.g. BENCH_ARGS="--batches 8 --steps 50 --peer 8". The backends' outcome
# classes against MuJoCo C: BENCH_ARGS="--check"; seconds a generation of 10 runs x 3
# generations: BENCH_ARGS="--evolve 10:3" (mjx-gripper bench --help; benchmarks/README.md).
BENCH_ARGS ?=

bench: $(VENV)/.installed
	$(VENV)/bin/mjx-gripper bench $(BENCH_ARGS)

.PHONY: robustness sweep report render print bench

# ---- the thesis's table side by side (mjx_gripper/reproduce.py; README.md "More commands")
#   make reproduce            profiles default + thesis (configs/<name>.toml): 4 objects x 3
#                             sizes x 3 seeds, 30 hands x 20 generations, the thesis's 0.9 ms
#                             timestep, into runs/reproduce/<profile>/ + runs/reproduce/report.md
#   make reproduce PROFILES="default fixed-gap=configs/default.toml:world.gap_rule=fixed"
#   make reproduce REPRO_ARGS=--report-only          rebuild the reports, evolve nothing
# A rerun skips finished runs and resumes partial ones; more REPRO_GENERATIONS or REPRO_SEEDS
# build a larger budget on the runs already there.
PROFILES ?= default thesis
REPRO_OUT ?= runs/reproduce
REPRO_SEEDS ?= 3
REPRO_POPULATION ?= 30
REPRO_GENERATIONS ?= 20
REPRO_ARGS ?=

reproduce: $(VENV)/.installed
	$(VENV)/bin/mjx-gripper reproduce $(foreach p,$(PROFILES),--profile $(p)) \
		--seeds $(REPRO_SEEDS) --population $(REPRO_POPULATION) \
		--generations $(REPRO_GENERATIONS) --backend $(BACKEND) --workers $(WORKERS) \
		--out $(REPRO_OUT) $(REPRO_ARGS)

.PHONY: reproduce

# make lint: ruff over the package, tests, benchmarks and notebooks (pyproject.toml's rules)
lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .

.PHONY: lint
