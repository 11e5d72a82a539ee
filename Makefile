# aifm — make targets (run `make help`)
SHELL := /bin/bash
CARGO ?= cargo
RUNS  ?= runs
PYTHON ?= python3
VENV  ?= .venv
VPY   := $(VENV)/bin/python
export VIRTUAL_ENV := $(abspath $(VENV))

.PHONY: help test lint fmt bench demo train golden clean venv develop pytest determinism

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
	    "rich>=13" "tensorboard>=2.14" "iceoryx2==0.10.*" "ray[rllib]>=2.50" \
	    "onnx>=1.16" "onnxruntime>=1.17" "safetensors>=0.4" "minari[hdf5]>=0.5" \
	    "import-linter>=2.1" "mypy>=1.10" "types-PyYAML"
	touch $@

venv: $(VENV)/.installed ## create the project venv with every Python dependency

develop: venv ## build the extension (release) into the venv
	cd $(CURDIR) && $(VENV)/bin/maturin develop --release -q
	$(CARGO) build --release -p aifm-shm

lint: develop ## rustfmt, clippy and rustdoc with warnings as errors; ruff; the Python layers (import-linter); mypy; stubtest of the built extension
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets --features aifm-core/cli -- -D warnings
	@# env-core/clippy.toml bans the platform libm's transcendental functions: clippy must reject
	@# each banned method planted in env-core/src/clippy_canary.rs (one error per clippy.toml entry)
	@bans=$$(grep -c 'path = ' env-core/clippy.toml); \
	found=$$($(CARGO) clippy -q -p aifm-core --lib -- --cfg aifm_clippy_canary -D warnings 2>&1 \
	    | grep -o 'use of a disallowed method `[^`]*`' | sort -u | wc -l); \
	if [ "$$found" -ne "$$bans" ]; then \
	    echo "clippy rejected $$found of the $$bans methods banned in env-core/clippy.toml"; exit 1; \
	fi; echo "clippy rejects all $$bans banned methods planted in env-core (clippy_canary.rs)"
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --workspace --features aifm-core/cli --no-deps -q
	$(VENV)/bin/ruff check python tests bench
	$(VENV)/bin/ruff format --check python tests bench
	$(VENV)/bin/lint-imports
	$(VENV)/bin/mypy python/aifm
	$(VPY) -m mypy.stubtest aifm._core

pytest: develop ## the Python tests
	$(VPY) -m pytest -q tests

test: lint ## lint, every Rust test (release), the determinism runs and every Python test
	$(CARGO) test --workspace --release
	$(MAKE) determinism
	$(MAKE) pytest

# The golden digests and full episodes (docs/architecture.md, "Determinism domain"), run again
# (a) with glibc forced onto its generic libm routines (after proving that the tunable took
# effect) and (b) from a `-C target-cpu=native` build in its own target dir (LTO off to keep the
# build short: Rust never contracts to FMA nor reorders float operations, so bits do not depend
# on it). Both must give the committed digests.
GENERIC_LIBM := glibc.cpu.hwcaps=-AVX2,-FMA,-AVX
DET_TESTS := --test golden --test golden_flight --test determinism
determinism: ## golden digests + full episodes under glibc's generic libm and from a target-cpu=native build
	@if getconf GNU_LIBC_VERSION >/dev/null 2>&1; then \
	    GLIBC_TUNABLES=$(GENERIC_LIBM) $(CARGO) test --release -p aifm-core --test determinism -- \
	        --ignored --exact glibc_generic_routines_are_in_use --nocapture && \
	    GLIBC_TUNABLES=$(GENERIC_LIBM) $(CARGO) test --release -p aifm-core $(DET_TESTS); \
	else echo "not glibc: the generic-libm run is skipped"; fi
	RUSTFLAGS="-C target-cpu=native" CARGO_TARGET_DIR=$(CURDIR)/target/native \
	CARGO_PROFILE_RELEASE_LTO=false CARGO_PROFILE_RELEASE_CODEGEN_UNITS=16 \
	    $(CARGO) test --release -p aifm-core $(DET_TESTS)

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
	AIFM_BLESS=1 $(CARGO) test --release -p aifm-core --test golden --test golden_flight --test determinism

clean:
	$(CARGO) clean
