# morpholander-jax. `make test` and `make train` set everything up on a fresh machine.
# Python 3.12 where one runs (jax 0.11.2, as on the GPU image), else python3 (3.11: jax 0.9.2)
PYTHON ?= $(shell python3.12 -c pass >/dev/null 2>&1 && echo python3.12 || echo python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
GPU ?= 0
EXTRA := $(if $(filter 1,$(GPU)),test$(comma)cuda,test)
comma := ,
WORLDS ?= 1,16,64,256
BENCH_FLAGS ?=
RUN ?= runs/default
# CONFIG: an experiment file, or a shipped one's name (morpholander_jax/experiments/: cpu, gpu, gpu_aero);
# empty: gpu on a GPU, cpu otherwise.
CONFIG ?=
SET ?=

SWEEP ?= morpholander_jax/experiments/sweep_cpu.py
SWEEP_OUT ?= runs/sweep_cpu
TRIALS ?= 16
EXPERIMENT ?= all
EVAL_SET ?=
# demo: terrain key (empty: the default terrain of morpholander_jax/demo.py, where levelling acts)
SEED ?=

.PHONY: install test test-all docs-check bench bench-gpu demo train resume soak export eval sweep clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@# a .venv of another Python is made anew
	@if [ -x $(PY) ] && [ "$$($(PY) -c 'import sys; print(sys.version_info[:2])')" != "$$($(PYTHON) -c 'import sys; print(sys.version_info[:2])')" ]; then rm -rf $(VENV); fi
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[$(EXTRA)]"
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q

test-all: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q -m ""

# README and docs/: links, image paths and make targets exist (plain Python, needs no install).
docs-check:
	$(PYTHON) tests/test_docs.py

bench: $(STAMP)
	$(PY) -m morpholander_jax bench --worlds $(WORLDS) $(BENCH_FLAGS)

# docs/performance.md's GPU tables: physics, env and PPO steps/s against world count, then the profile.
bench-gpu: $(STAMP)
	$(PY) -m morpholander_jax bench --worlds 1024,4096,16384 --env --train --out runs/bench_gpu
	$(PY) -m morpholander_jax bench --worlds 16384,65536 --out runs/bench_gpu_worlds
	$(PY) -m morpholander_jax bench --worlds 16384 --profile --out runs/bench_gpu_profile

demo: $(STAMP)
	$(PY) -m morpholander_jax demo --out runs/demo $(if $(SEED),--seed $(SEED))

train: $(STAMP)
	$(PY) -m morpholander_jax train $(if $(CONFIG),--config $(CONFIG)) --out $(RUN) $(foreach s,$(SET),--set $(s))

resume: $(STAMP)
	$(PY) -m morpholander_jax train --resume $(RUN)

# docs/training.md's kill table: a small CPU run SIGKILLed at 20 random moments, resumed after each
soak: $(STAMP)
	$(PY) scripts/soak_resume.py --out runs/soak

export: $(STAMP)
	$(PY) -m morpholander_jax export --run $(RUN)

eval: $(STAMP)
	$(PY) -m morpholander_jax eval --policy $(RUN) --experiment $(EXPERIMENT) --trials $(TRIALS) --out $(RUN)/eval $(foreach s,$(EVAL_SET),--set $(s))

sweep: $(STAMP)
	$(PY) -m morpholander_jax sweep --config $(SWEEP) --out $(SWEEP_OUT) $(foreach s,$(SET),--set $(s))

clean:
	rm -rf $(VENV) .jax_cache runs
