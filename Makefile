# SafeCast — every target installs what it needs into .venv first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint simulate data-stats ablation compare sim2real bench bench-data bench-infer

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

QUICK := --config experiments/sumo.yaml --config experiments/quick.yaml

## The main job on the built-in default dataset (SUMO): simulate -> statistics -> fit -> test
## -> RMSE table beside constant velocity (quick profile, about 10 min on 2 CPU cores).
run: $(STAMP)
	$(BIN)/safecast simulate
	$(BIN)/safecast data-stats --config experiments/sumo.yaml
	WANDB_MODE=offline $(BIN)/safecast run $(QUICK)

## Experiment matrices (resumable: rerun the same command to finish an interrupted one).
## DATA = a config in experiments/ (sumo, ngsim, highd, apolloscape, mocad); PROFILE = a budget
## overlay in experiments/ (ablation: about 1 h for the SUMO ablation) or "full" for the
## dataset config's own budget; SEEDS and METHODS are comma-separated; ARGS adds CLI options.
DATA ?= sumo
PROFILE ?= ablation
SEEDS ?= 0,1,2
METHODS ?=
MATRIX = --config experiments/$(DATA).yaml $(if $(filter full,$(PROFILE)),,--config experiments/$(PROFILE).yaml) \
	$(if $(METHODS),--methods $(METHODS)) $(ARGS)

## Methods A-G and SafeCast(-RSS) x SEEDS: <default_root_dir>/ablation/ablation.{md,csv,png}.
ablation: $(STAMP)
	WANDB_MODE=offline $(BIN)/safecast ablation $(MATRIX) --seeds $(SEEDS)

## SafeCast, SafeCast-small, CS-LSTM and constant velocity on one split (seed 0 unless SEEDS
## is given on the command line): <default_root_dir>/compare/compare.md.
compare: $(STAMP)
	WANDB_MODE=offline $(BIN)/safecast compare $(MATRIX) --seeds $(if $(filter command line,$(origin SEEDS)),$(SEEDS),0)

## Sim-to-real: the checkpoint CKPT (default: the best of `make run`) tested on every window of
## the real NGSIM US-101 recordings in US101 (default: the shared ones), CV beside it.
CKPT ?= $(firstword $(wildcard outputs/sumo/checkpoints/best-*.ckpt))
US101 ?= ../shared/data/ngsim_us101
sim2real: $(STAMP)
	WANDB_MODE=offline $(BIN)/safecast test --config experiments/ngsim.yaml \
		--data.init_args.paths '[$(US101)]' --data.init_args.split_fractions '[0, 0, 1]' \
		--trainer.logger false --trainer.default_root_dir outputs/sim2real \
		--ckpt_path $(or $(CKPT),$(error no checkpoint: run make run first, or give CKPT=path))

## The test suite.
test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

simulate: $(STAMP)
	$(BIN)/safecast simulate

data-stats: $(STAMP)
	$(BIN)/safecast data-stats --config experiments/sumo.yaml

## Benchmarks (printed, never asserted).
bench: bench-data bench-infer

bench-infer: $(STAMP)
	$(BIN)/python benchmarks/bench_infer.py

bench-data: $(STAMP)
	$(BIN)/python benchmarks/bench_data.py
