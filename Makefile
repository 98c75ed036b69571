# SafeCast — every target installs what it needs into .venv first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: help install run test test-all lint simulate data-stats ablation compare sim2real bench bench-data bench-infer bench-agents \
	bench-train bench-compare bench-cli gpu-check gpu-carry tables

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

.DEFAULT_GOAL := help
## This list: every target with the first sentence of its comment, wrapped.
help:
	@awk 'function show(name, text,   n, words, i, line) { \
			sub(/\. .*/, ".", text); n = split(text, words, " "); line = sprintf("  make %-14s", name); \
			for (i = 1; i <= n; i++) { if (length(line) + length(words[i]) > 98) { print line; \
				line = sprintf("%21s", "") } line = line " " words[i] } print line } \
		/^## /{doc = doc (doc ? " " : "") substr($$0, 4); next} /^$$/{doc = ""; next} \
		/^[a-z][a-z0-9-]*:/{if (doc) show(substr($$1, 1, length($$1) - 1), doc); doc = ""}' \
		$(firstword $(MAKEFILE_LIST))

## Create .venv and install the package into it (every other target does it first).
install: $(STAMP)

QUICK := --config experiments/sumo.yaml --config experiments/quick.yaml

## The main job on the built-in default dataset (SUMO): simulate -> statistics -> fit -> test
## -> RMSE table beside constant velocity (quick profile, about 10 min on 2 CPU cores); then,
## where real NGSIM US-101 recordings are at US101 (the shared ones by default), sim-to-real:
## the SUMO model fine-tuned on 70 % of their scenario groups (meta/scenario_groups.csv; by
## vehicle where there is no such table) with seed 42 and MEMBER_SEEDS (default 1 2), the
## fine-tuned runs joined into one ensemble checkpoint (outputs/sim2real/best.ckpt) and tested
## on the unseen groups, and the SUMO model alone on the same vehicles (about 5 min more).
## Rerunning it resumes an interrupted job (--ckpt_path last) and reuses a finished one.
US101_SHARED := ../shared/data/ngsim_us101
US101 ?= $(US101_SHARED)
GROUPS = $(wildcard $(US101)/meta/scenario_groups.csv)
ADAPT = --config experiments/sim2real.yaml --data.init_args.paths '[$(US101)]' \
	--data.init_args.groups $(if $(GROUPS),$(GROUPS),null)
FINETUNE = $(ADAPT) --model.init_checkpoint outputs/sumo/best.ckpt --ckpt_path last
MEMBER_SEEDS ?= 1 2
MEMBERS = [$(subst $(space),$(comma),$(foreach s,$(MEMBER_SEEDS),outputs/sim2real/seed$(s)/checkpoints/last.ckpt))]
space := $(subst ,, )
comma := ,
run: $(STAMP)
	$(BIN)/safecast simulate
	$(BIN)/safecast data-stats --config experiments/sumo.yaml
	WANDB_MODE=offline $(BIN)/safecast run $(QUICK) --ckpt_path last
	@if [ -d "$(US101)" ]; then \
		WANDB_MODE=offline $(BIN)/safecast run $(FINETUNE) && \
		for s in $(MEMBER_SEEDS); do WANDB_MODE=offline $(BIN)/safecast fit $(FINETUNE) --seed_everything $$s \
			--trainer.default_root_dir outputs/sim2real/seed$$s || exit 1; done && \
		$(BIN)/safecast ensemble --ckpt_path outputs/sim2real/checkpoints/last.ckpt --members '$(MEMBERS)' \
			--out outputs/sim2real/best.ckpt && \
		echo "The ensemble of the fine-tuned seeds (outputs/sim2real/best.ckpt), on the same unseen vehicles:" && \
		$(BIN)/safecast test $(ADAPT) --trainer.logger false --ckpt_path outputs/sim2real/best.ckpt && \
		echo "The SUMO model without fine-tuning, on the same unseen vehicles:" && \
		$(BIN)/safecast test $(ADAPT) --trainer.logger false --ckpt_path outputs/sumo/best.ckpt; \
	else echo "no real US-101 recordings at $(US101): sim-to-real fine-tuning skipped"; fi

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

## Methods A-G and SafeCast(-RSS) x SEEDS: <default_root_dir>/ablation/ablation.{md,csv,png,html}.
ablation: $(STAMP)
	WANDB_MODE=offline $(BIN)/safecast ablation $(MATRIX) --seeds $(SEEDS)

## SafeCast, SafeCast-small, CS-LSTM and constant velocity on one split (seed 0 unless SEEDS
## is given on the command line): <default_root_dir>/compare/compare.{md,csv,png,html}.
compare: $(STAMP)
	WANDB_MODE=offline $(BIN)/safecast compare $(MATRIX) --seeds $(if $(filter command line,$(origin SEEDS)),$(SEEDS),0)

## Sim-to-real on recordings the models never saw: the fine-tuned model of `make run` (CKPT,
## default outputs/sim2real/best.ckpt) and the SUMO model alone (SUMO_CKPT) tested on every
## window of the NGSIM US-101 files in US101, CV beside them. On the shared files, which the
## fine-tuning trained on, only their unseen test groups are scored; other files the fine-tuning
## read (make run US101=...) are refused by safecast test, which names the split options.
CKPT ?= outputs/sim2real/best.ckpt
SUMO_CKPT ?= outputs/sumo/best.ckpt
UNSEEN = $(if $(filter $(US101_SHARED),$(US101)),,--data.init_args.split_fractions '[0, 0, 1]')
sim2real: $(STAMP)
	@for ckpt in $(SUMO_CKPT) $(CKPT); do \
		test -f $$ckpt || { echo "no checkpoint $$ckpt: run make run first, or give CKPT=path"; exit 2; }; \
		echo "== $$ckpt on $(US101)"; \
		WANDB_MODE=offline $(BIN)/safecast test $(ADAPT) $(UNSEEN) --trainer.logger false \
			--ckpt_path $$ckpt || exit 1; \
	done

## Rewrite every results table of README.md and docs/ from the records in docs/results/
## (`make tables CHECK=true` only lists the stale ones; the test suite fails on any).
CHECK ?= false
tables: $(STAMP)
	$(BIN)/safecast tables --check $(CHECK)

## The fast tier (about a minute): every test not marked slow, on 2 pytest workers; pytest's
## JUnit report and the run's facts in outputs/tests/fast (the record of docs/testing.md's table).
test: $(STAMP)
	WANDB_MODE=offline $(BIN)/python -m pytest -q -m "not slow" -n 2 --dist loadfile \
		--junitxml=outputs/tests/fast/junit.xml

## Both tiers (what CI runs, several minutes): training, subprocesses, SUMO, ONNX, the browser;
## the property tests at 100 examples; the 15 slowest tests printed; the record in outputs/tests/all.
test-all: $(STAMP)
	WANDB_MODE=offline $(BIN)/python -m pytest -q --hypothesis-profile=thorough --durations=15 \
		-n 2 --dist loadfile --junitxml=outputs/tests/all/junit.xml

## ruff check and ruff format --check (CI runs it before the tests).
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

## Simulate the SUMO default recordings into the cache (the first step of make run).
simulate: $(STAMP)
	$(BIN)/safecast simulate

## The SUMO default's statistics: recordings, samples per split, maneuvers, speeds.
data-stats: $(STAMP)
	$(BIN)/safecast data-stats --config experiments/sumo.yaml

## Benchmarks (printed, never asserted); `make bench` also writes them, with the date and the
## machine, to benchmarks/results.md.
bench: SHELL := /bin/bash
bench: $(STAMP)
	set -o pipefail; { echo "# make bench, $$(date -u +%Y-%m-%dT%H:%MZ), $$(nproc) CPU cores, $$(uname -m)"; echo; echo '```'; \
	  $(BIN)/python -m benchmarks.bench_data && $(BIN)/python -m benchmarks.bench_infer --device $(DEVICE) && \
	  $(BIN)/python -m benchmarks.bench_agents && $(BIN)/python -m benchmarks.bench_train || exit 1; \
	  echo '```'; } | tee benchmarks/results.md

## The forward at 8 against 48 agents on dense synthetic scenes.
bench-agents: $(STAMP)
	$(BIN)/python -m benchmarks.bench_agents

## Training steps per second on the SUMO quick profile.
bench-train: $(STAMP)
	$(BIN)/python -m benchmarks.bench_train

## Inference ms per 128-batch, SafeCast, SafeCast-small and CS-LSTM, 2 and 1 threads (DEVICE=cuda).
DEVICE ?= cpu
bench-infer: $(STAMP)
	$(BIN)/python -m benchmarks.bench_infer --device $(DEVICE)

## How fast the command line answers: safecast --version, --help and each <command> --help,
## fresh interpreters (TREE= another checkout, e.g. a worktree of an older commit).
TREE ?= .
bench-cli: $(STAMP)
	$(BIN)/python -m benchmarks.bench_cli --tree $(TREE)

## The prepared GPU check: a 300-step bf16 fit, its test and bench-infer on CUDA (gpu_check.md).
gpu-check: $(STAMP)
	benchmarks/gpu_check.sh

## What a GPU machine without this package's requirements needs for gpu-check, in .gpu/ (a few
## MB: the pure-Python wheels its image lacks, at the versions .venv holds, and a copy of the
## ApolloScape files); see the README's GPU section for the command that uses them there.
GPU_WHEELS := omegaconf jsonargparse docstring-parser typeshed-client lightning \
	lightning-utilities torchmetrics
APOLLOSCAPE ?= ../shared/data/apolloscape/prediction_train
gpu-carry: $(STAMP)
	rm -rf .gpu && mkdir -p .gpu/whl
	$(BIN)/python -m pip download --quiet --no-deps --only-binary=:all: -d .gpu/whl $$($(BIN)/python \
		-c "import importlib.metadata as m; print(*(f'{p}=={m.version(p)}' for p in '$(GPU_WHEELS)'.split()))")
	cp -r $(APOLLOSCAPE) .gpu/apolloscape
	du -sh .gpu

## Preprocessing rows per second and peak memory per file.
bench-data: $(STAMP)
	$(BIN)/python -m benchmarks.bench_data

## Before/after: the SUMO and ApolloScape training steps and the 8- vs 48-agent forward of git
## revisions REVS, interleaved over REPS (default 3) repetitions in one run.
REVS ?= e7b8f91 HEAD
bench-compare: $(STAMP)
	benchmarks/compare_revisions.sh $(REVS)
