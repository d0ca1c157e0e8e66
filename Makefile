# Two entry points, both safe as the very first command on a fresh clone:
#   make reproduce [QUICK=1] [SCHEDULER=tcp://HOST:8786]
#                              every notebook through papermill -> data/ and figures/
#   make test                  the whole pytest suite (notebooks at reduced scale)
#   make verify [STUDY=name [SEEDS=100,101]] [FULL=1]   every committed study checked here
SHELL := /bin/bash
# a failing command in a pipeline (a benchmark piped through tee) fails the target
.SHELLFLAGS := -eu -o pipefail -c
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
KERNEL := coverage-drl
QUICK  ?= 0

# One numerical code path on every x86-64 CPU with AVX2 (replication.experiment.codepaths.PINNED; a test
# checks these are its values). `?=`: a value the environment already sets is kept, and
# replication warns that results may then differ from the committed ones.
export MKL_CBWR ?= AVX2
export ATEN_CPU_CAPABILITY ?= avx2
export ONEDNN_MAX_CPU_ISA ?= AVX2
export OPENBLAS_CORETYPE ?= Haswell
export NUMBA_CPU_NAME ?= haswell
export NPY_DISABLE_CPU_FEATURES ?= X86_V4,AVX512_ICL,AVX512_SPR

.PHONY: all env reproduce readme test verify lab site benchmarks clean-results

all: test

# The venv is rebuilt only when environment.txt or pyproject.toml changes (idempotent).
$(STAMP): environment.txt pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r environment.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	$(PY) -m ipykernel install --sys-prefix --name $(KERNEL) --display-name "Python (coverage-drl)" >/dev/null
	@touch $(STAMP)

env: $(STAMP)

reproduce: $(STAMP)
	$(PY) -m replication.tools.reproduce $(if $(filter 1,$(QUICK)),--quick,) $(if $(SCHEDULER),--scheduler $(SCHEDULER),)
	$(if $(filter 1,$(QUICK)),,$(PY) -m replication.tools.readme)

readme: $(STAMP)
	$(PY) -m replication.tools.readme

# The suite on TEST_WORKERS processes (pytest-xdist; auto: one per core), each test file whole on
# one of them, the longest first (tests/conftest.py: LONGEST_FIRST); tests/test_nbval.py among them
# runs every notebook as its users run it, cell by cell under `pytest --nbval-lax` in a process of
# its own, at the smallest scale each notebook's guard accepts (COVERAGE_DRL_QUICK=smallest;
# outputs into data/quick and figures/quick).
TEST_WORKERS ?= auto
test: $(STAMP)
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder

# Every registered study (STUDY=name: one): its table rebuilt from its committed per-seed
# evidence, then a sample of its seeds retrained from an empty store and compared bitwise
# (replication.tools.verify)
verify: $(STAMP)
	$(PY) -m replication.tools.verify $(if $(STUDY),--study $(STUDY),) $(if $(SEEDS),--seeds $(SEEDS),) $(if $(filter 1,$(FULL)),--full,)

# JupyterLab on the project's kernel ("Python (coverage-drl)"), widget progress bars included;
# as any user, root too (JupyterLab refuses root without --allow-root); it prints the URL.
# LAB_ARGS: more JupyterLab options (e.g. --no-browser --port=8899).
LAB_ROOT := $(if $(filter 0,$(shell id -u)),--allow-root,)
lab: $(STAMP)
	$(VENV)/bin/jupyter lab notebooks/ $(LAB_ROOT) $(LAB_ARGS)

# A static HTML report of the executed notebooks (figures/notebooks/) and the README, in site/
site: $(STAMP)
	$(PY) -m replication.tools.site

# Each benchmark's printed output is kept in benchmarks/*_result.md and shown in the README; a
# failing benchmark stops the target (pipefail) before its result file is replaced.
# PHASES_STORES: NOTEBOOK=PATH of the stores paper-scale runs filled (benchmarks/phases.py).
benchmarks: $(STAMP)
	$(PY) benchmarks/apc.py | tee benchmarks/.apc.tmp && mv benchmarks/.apc.tmp benchmarks/apc_result.md
	$(PY) benchmarks/dqn.py | tee benchmarks/.dqn.tmp && mv benchmarks/.dqn.tmp benchmarks/dqn_result.md
	$(PY) benchmarks/update_gflops.py | tee benchmarks/.gflops.tmp && mv benchmarks/.gflops.tmp benchmarks/update_gflops_result.md
	$(PY) benchmarks/phases.py $(foreach s,$(PHASES_STORES),--store $(s)) | tee benchmarks/.phases.tmp && mv benchmarks/.phases.tmp benchmarks/phases_result.md
	$(PY) benchmarks/sweep.py | tail -1 | tee benchmarks/.sweep.tmp && mv benchmarks/.sweep.tmp benchmarks/sweep_result.md
	$(PY) benchmarks/rrt_step.py | tee benchmarks/.rrt.tmp && mv benchmarks/.rrt.tmp benchmarks/rrt_step_result.md
	$(PY) benchmarks/highway.py | tee benchmarks/.highway.tmp && mv benchmarks/.highway.tmp benchmarks/highway_result.md
	$(PY) benchmarks/highway_profile.py | tee benchmarks/.highway_profile.tmp && mv benchmarks/.highway_profile.tmp benchmarks/highway_profile_result.md
	$(PY) benchmarks/compiled_math.py | tee benchmarks/.compiled_math.tmp && mv benchmarks/.compiled_math.tmp benchmarks/compiled_math_result.md
	$(PY) benchmarks/tsne_descent.py | tee benchmarks/.tsne.tmp && mv benchmarks/.tsne.tmp benchmarks/tsne_descent_result.md
	$(PY) benchmarks/tsne_phases.py | tee benchmarks/.tsne_phases.tmp && mv benchmarks/.tsne_phases.tmp benchmarks/tsne_phases_result.md
	$(PY) benchmarks/codepaths.py | tee benchmarks/.codepaths.tmp && mv benchmarks/.codepaths.tmp benchmarks/codepaths_result.md
	$(PY) benchmarks/verify.py | tee benchmarks/.verify.tmp && mv benchmarks/.verify.tmp benchmarks/verify_result.md
	$(PY) benchmarks/intervals.py | tee benchmarks/.intervals.tmp && mv benchmarks/.intervals.tmp benchmarks/intervals_result.md
	$(PY) benchmarks/commands.py --line benchmarks/commands_line.md | tee benchmarks/.commands.tmp && mv benchmarks/.commands.tmp benchmarks/commands_result.md
	$(PY) benchmarks/callback.py | tee benchmarks/.callback.tmp && mv benchmarks/.callback.tmp benchmarks/callback_result.md
	$(PY) -m replication.tools.readme

# What runs wrote and git ignores (the stores, executed copies, quick and tiny folders); never
# a committed file (the studies' evidence that `make verify` reads stays)
clean-results:
	git clean -fdX -- data figures
