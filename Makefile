# icrcage — entry points. Every target that needs Python first runs scripts/bootstrap.sh,
# which (re)builds .venv/ from environment.lock when it is missing or stale and is a no-op
# otherwise. See README.md.

SHELL := /bin/bash
.DEFAULT_GOAL := help

VENV  := .venv
PY    := $(VENV)/bin/python
SMK   := $(VENV)/bin/snakemake
CORES ?= all
# extra arguments, e.g. make run SNAKEMAKE_ARGS="-n"   /   make test PYTEST_ARGS="-k icr -x"
SNAKEMAKE_ARGS ?=
PYTEST_ARGS ?=

.PHONY: help venv run quick test lint bench lock check-lock gpu slurm-test slurm-bench survey

help:
	@echo "make run     set up .venv if needed, then run the whole pipeline (snakemake --cores $(CORES))"
	@echo "make test    set up .venv if needed, then run the test suite (pytest -q)"
	@echo "make quick   the pipeline with the small 'quick' experiment"
	@echo "make lint    snakemake --lint"
	@echo "make slurm-test  tests/test_slurm.py on a local single-node Slurm (root; scripts/slurm-local.sh)"
	@echo "make bench   benchmarks/icr_backends.py"
	@echo "make slurm-bench  benchmarks/slurm.py --up: quick experiment, local vs a local Slurm (root)"
	@echo "make survey  build the paper's expert survey plan, then serve the survey app on 127.0.0.1:8000"
	@echo "make venv    only set up .venv from environment.lock"
	@echo "make lock    regenerate environment.lock from pyproject.toml (uv)"
	@echo "make gpu     add the GPU extra (environment.gpu.lock: pycuda, built against CUDA) to .venv"

venv:
	@bash scripts/bootstrap.sh

run: venv
	$(SMK) --cores $(CORES) $(SNAKEMAKE_ARGS)

quick: venv
	$(SMK) --cores $(CORES) $(SNAKEMAKE_ARGS) --config overrides="experiment=quick"

test: venv
	$(PY) -m pytest -q $(PYTEST_ARGS)

lint: venv
	$(SMK) --lint

# the quick experiment through a Slurm started on this machine (root + apt), then taken down
slurm-test: venv
	$(PY) -m pytest -q -m slurm tests/test_slurm.py $(PYTEST_ARGS)

bench: venv
	$(PY) benchmarks/icr_backends.py

# the quick experiment with the local executor and through a Slurm started here, side by side
slurm-bench: venv
	$(PY) benchmarks/slurm.py --up

# The grasp survey (docs/survey.md): the paper's expert plan (its DAG: features, the D_S network),
# then the web app on it until Ctrl-C; invite raters with `.venv/bin/icrcage survey invite NAME`.
survey: venv
	$(SMK) --cores $(CORES) $(SNAKEMAKE_ARGS) results/survey/expert/plan.parquet
	$(VENV)/bin/icrcage survey serve

lock:
	@bash scripts/lock.sh

# The GPU extra: pycuda, compiled here against the CUDA toolkit (nvcc on PATH) and the NVIDIA driver.
gpu: venv
	@bash scripts/install-gpu.sh $(PY)

check-lock:
	@bash scripts/check-lock.sh environment.lock && echo "environment.lock: ok"
