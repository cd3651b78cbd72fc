# Two commands: `make run` and `make test`. Each sets up what is missing first.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
export OMPI_MCA_rmaps_base_oversubscribe := 1
# Keep each rank single-threaded: 2 cores, 2 ranks.
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1
NP ?= 2
OUT ?= results/single-fiber
OUT_AT1 ?= results/single-fiber-at1
# The benchmark at the paper's resolution (h_fine = l/2, the scene's own value), first with
# the paper's AT2 model (1.2-2.2 min on 2 cores), then with AT1, where the paper's four
# stages separate (3.6 min). `make run RUN_ARGS="--set mesh.h_fine=0.0009"`: 30 s + 40 s.
RUN_ARGS ?=

.PHONY: setup run test test-serial test-mpi clean

setup:
	@bash scripts/setup.sh

run: setup
	@echo "make run: single-fiber benchmark (quarter cell, paper data) $(RUN_ARGS) on $(NP) ranks -> $(OUT)"
	mpirun -n $(NP) $(VENV)/bin/pfpetsc run --out $(OUT) --force $(RUN_ARGS)
	@echo "make run: the same with the AT1 phase field (scene single-fiber-at1) -> $(OUT_AT1)"
	mpirun -n $(NP) $(VENV)/bin/pfpetsc run single-fiber-at1 --out $(OUT_AT1) --force $(RUN_ARGS)

test: setup
	@bash scripts/run_tests.sh

clean:
	rm -rf results .pytest_cache
