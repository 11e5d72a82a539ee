# aifm — make targets (run `make help`)
SHELL := /bin/bash
CARGO ?= cargo
RUNS  ?= runs
PYTHON ?= python3
VENV  ?= .venv
VPY   := $(VENV)/bin/python
export VIRTUAL_ENV := $(abspath $(VENV))

.PHONY: help test lint fmt bench demo train golden clean venv develop pytest

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-8s %s\n", $$1, $$2}'

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install -q "uv>=0.5"
	# uv unpacks straight into a cache that it hard-links into the venv: torch's CUDA wheels
	# take ~6 GB on disk instead of ~10 GB (pip keeps the wheels beside the installed files).
	UV_CACHE_DIR=$(abspath $(VENV))/.uv-cache UV_LINK_MODE=hardlink \
	$(VENV)/bin/uv pip install -q --python $(VPY) "maturin>=1.5,<2" "pytest>=8" "hypothesis>=6" "ruff>=0.5" "numpy>=1.24" \
	    "gymnasium>=1.0" "stable-baselines3>=2.3" "matplotlib>=3.7" "pyyaml>=6" "tqdm>=4.60" \
	    "rich>=13" "tensorboard>=2.14" "iceoryx2==0.10.*" "ray[rllib]>=2.50"
	touch $@

venv: $(VENV)/.installed ## create the project venv with every Python dependency

develop: venv ## build the extension (release) into the venv
	cd $(CURDIR) && $(VENV)/bin/maturin develop --release -q
	$(CARGO) build --release -p aifm-shm

lint: venv ## rustfmt check, clippy with warnings as errors, ruff
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets --features aifm-core/cli -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --workspace --features aifm-core/cli --no-deps -q
	$(VENV)/bin/ruff check python tests bench
	$(VENV)/bin/ruff format --check python tests bench

pytest: develop ## the Python tests
	AIFM_UPSTREAM_RAY=1 $(VPY) -m pytest -q tests

test: lint ## lint, every Rust test (release) and every Python test
	$(CARGO) test --workspace --release
	$(MAKE) pytest

fmt: ## format the code
	$(CARGO) fmt --all

bench: develop ## core criterion benchmarks, every env-stepping path, shared memory, Ray (README tables)
	$(CARGO) bench -p aifm-core --bench core -- --noplot
	$(VPY) bench/bench_envs.py --task heading
	$(VPY) bench/bench_shm.py --task heading
	$(VPY) bench/bench_ray.py --task heading

TRAIN_RUN ?= $(RUNS)/ppo/AIFM-Heading-v0

train: develop ## main job: train PPO on AIFM/Heading-v0 (shipped config, ~3 min on 2 cores), then its report vs the PID
	$(VPY) -m aifm train --algo ppo --env AIFM/Heading-v0 --out $(TRAIN_RUN) --force
	$(VPY) -m aifm evaluate $(TRAIN_RUN) --compare pid --episodes 100

demo: ## the seed paper's tethered study, written under runs/tethered/
	$(CARGO) build --release -p aifm-core --features cli --bin aifm-sim
	mkdir -p $(RUNS)/tethered
	./target/release/aifm-sim tethered --offsets=-5,0,5 --speed 5 --frequency 4 \
	    --csv $(RUNS)/tethered/constant_speed --json > $(RUNS)/tethered/constant_speed.json
	./target/release/aifm-sim tethered --offsets=-5,0,5 --speed 5 --throttle 0.5424 \
	    --csv $(RUNS)/tethered/motor --json > $(RUNS)/tethered/motor.json
	./target/release/aifm-sim tethered --offsets=-5,0,5 --speed 5 --frequency 4
	./target/release/aifm-sim tethered --offsets=-5,0,5 --speed 5 --throttle 0.5424
	@echo "CSV and JSON written under $(RUNS)/tethered/"

golden: ## regenerate the golden digests (commit them with a reason)
	AIFM_BLESS=1 $(CARGO) test --release -p aifm-core --test golden --test golden_flight

clean:
	$(CARGO) clean
