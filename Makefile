# aifm — make targets (run `make help`)
SHELL := /bin/bash
CARGO ?= cargo
RUNS  ?= runs
PYTHON ?= python3
VENV  ?= .venv
VPY   := $(VENV)/bin/python
export VIRTUAL_ENV := $(abspath $(VENV))

.PHONY: help test lint fmt bench demo train golden clean venv venv-train develop develop-ray \
	pytest pytest-ray wheel test-wheel determinism

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-11s %s\n", $$1, $$2}'

# --- venvs: every package list is pyproject.toml's (its extras and build-system requires) ---
# uv unpacks wheels once into this cache and hard-links them into every venv (torch's CUDA wheels
# are ~5 GB): the Ray venv costs little more than Ray itself. Keep it on the venvs' filesystem.
UV_CACHE_DIR ?= $(CURDIR)/.uv-cache
export UV_CACHE_DIR
export UV_LINK_MODE ?= hardlink
RAY_VENV ?= .venv-ray
# $(call install,VENV,EXTRAS[,MORE REQUIREMENTS]): create VENV if needed and install into it
# aifm's dependencies, its build requirements (maturin) and the given extras of pyproject.toml.
define install
	test -x $(1)/bin/python || $(PYTHON) -m venv $(1)
	test -x $(1)/bin/uv || $(1)/bin/python -m pip install -q "uv>=0.5"
	$(PYTHON) tools/requirements.py build > $(1)/build-requirements.txt
	$(1)/bin/uv pip install -q --python $(1)/bin/python -r $(1)/build-requirements.txt \
	    -r pyproject.toml $(foreach e,$(2),--extra $(e)) $(3)
endef

# make train's venv: aifm[train] (SB3, torch, ...), no Ray
$(VENV)/.train: pyproject.toml tools/requirements.py
	$(call install,$(VENV),train)
	touch $@

# + the dev tools (pytest, ruff, zig, auditwheel): what make test needs besides Ray
$(VENV)/.dev: $(VENV)/.train
	$(call install,$(VENV),train export dev)
	touch $@

# Ray and RLlib in their own venv, on Gymnasium's lowest supported version (Ray pins it)
$(RAY_VENV)/.installed: pyproject.toml tools/requirements.py
	$(call install,$(RAY_VENV),train ray dev,"$$($(PYTHON) tools/requirements.py lowest gymnasium)")
	touch $@

venv: $(VENV)/.dev ## the project venv .venv: aifm[train,export,dev] (no Ray)

venv-train: $(VENV)/.train ## the lean venv make train needs: aifm[train] and maturin

develop: $(VENV)/.train ## build the extension (release) into .venv, and aifm-server
	cd $(CURDIR) && $(VENV)/bin/maturin develop --release -q
	$(CARGO) build --release -p aifm-shm

develop-ray: $(RAY_VENV)/.installed develop ## the same extension into the Ray venv (no rebuild)
	VIRTUAL_ENV=$(abspath $(RAY_VENV)) $(VENV)/bin/maturin develop --release -q

lint: develop venv ## rustfmt, clippy and rustdoc with warnings as errors; ruff; the Python layers (import-linter); mypy; stubtest of the built extension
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
	$(VENV)/bin/ruff check python tests bench tools
	$(VENV)/bin/ruff format --check python tests bench tools
	$(VENV)/bin/lint-imports
	$(VENV)/bin/mypy python/aifm
	$(VPY) -m mypy.stubtest aifm._core

# The Ray tests (marker ray) run in the Ray venv; the env, vector and SB3 tests (marker
# gym_range, tests/conftest.py) in both venvs, i.e. on the newest (.venv) and the lowest
# (.venv-ray) Gymnasium of the supported range; every other test in .venv.
pytest: develop venv ## the Python tests without Ray (Gymnasium's newest version)
	AIFM_VENV_ROLE=main $(VPY) -m pytest -q tests -m "not ray"

pytest-ray: develop-ray ## mypy with Ray's types, the Ray tests, and the env/vector/SB3 tests on the lowest Gymnasium
	$(RAY_VENV)/bin/mypy python/aifm
	AIFM_VENV_ROLE=ray $(RAY_VENV)/bin/python -m pytest -q tests -m "ray or gym_range"

test: lint ## lint, every Rust test (release code, Cargo's ci profile), the determinism runs, every Python test (both venvs), the wheel test
	$(CARGO) test --workspace --profile ci
	$(MAKE) determinism
	$(MAKE) pytest
	$(MAKE) pytest-ray
	$(MAKE) test-wheel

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

# --- the wheel: abi3 (Python >= 3.11), manylinux_2_28, aifm-server inside (aifm/bin/) ---
# maturin --zig links with zig against glibc 2.28 (its built-in cargo-zigbuild) and checks the
# result like auditwheel. The server is built first the same way, as maturin's wheel of the
# aifm-shm binary (same compiler settings: the crates both share are compiled once), unpacked
# into python/aifm/bin/ for the second build to pack next to the extension, then removed.
MANYLINUX ?= 2_28
ZIG_BUILD = PATH="$(abspath $(VENV))/bin:$$PATH" $(abspath $(VENV))/bin/maturin build --release -q --zig \
	--compatibility manylinux_$(MANYLINUX)
SERVER_WHEEL := target/wheel-server

wheel: venv ## dist/aifm-*.whl: extension and aifm-server for any Linux with glibc >= 2.28
	rm -rf dist python/aifm/bin $(SERVER_WHEEL)
	# from its own folder: maturin would otherwise read aifm's pyproject.toml
	cd bindings/shm && $(ZIG_BUILD) -b bin -o $(CURDIR)/$(SERVER_WHEEL)
	$(VPY) -m zipfile -e $(SERVER_WHEEL)/aifm_shm-*.whl $(SERVER_WHEEL)/unpacked
	install -D -m 755 $(SERVER_WHEEL)/unpacked/aifm_shm-*.data/scripts/aifm-server \
	    python/aifm/bin/aifm-server
	$(ZIG_BUILD) -o dist; rc=$$?; rm -rf python/aifm/bin; exit $$rc
	$(VENV)/bin/auditwheel show dist/aifm-*.whl

# make test builds its wheel without fat LTO (half the build time; the same code and bits, and
# packaging, linking and the manylinux check do not depend on it); `make wheel` alone is fat.
test-wheel: export CARGO_PROFILE_RELEASE_LTO = false
test-wheel: export CARGO_PROFILE_RELEASE_CODEGEN_UNITS = 16
test-wheel: wheel ## build the wheel (LTO off) and install it in a fresh venv without Rust on PATH, and use it
	AIFM_WHEEL="$$(ls dist/aifm-*.whl)" $(VPY) -m pytest -q tests/test_wheel.py

fmt: ## format the code
	$(CARGO) fmt --all

# the bench extra's reference simulators (EnvPool, MuJoCo) in the project venv
$(VENV)/.bench: $(VENV)/.dev
	$(call install,$(VENV),train export dev bench)
	touch $@

bench: develop develop-ray $(VENV)/.bench ## core criterion benchmarks, memory per env, every env-stepping path (with MuJoCo/EnvPool references), shared memory, Ray (README tables)
	$(CARGO) bench -p aifm-core --bench core -- --noplot
	$(CARGO) test --release -p aifm-core --test no_alloc memory_per_env -- --nocapture
	$(VPY) bench/bench_envs.py --task heading
	$(VPY) bench/bench_shm.py --task heading
	$(RAY_VENV)/bin/python bench/bench_ray.py --task heading

TRAIN_RUN ?= $(RUNS)/ppo/AIFM-Heading-v1

TRAIN_CMD = $(VPY) -m aifm train --algo ppo --env AIFM/Heading-v1 --out $(TRAIN_RUN) --force
EVAL_CMD = $(VPY) -m aifm evaluate $(TRAIN_RUN) --compare pid --episodes 100

train: develop ## main job: train PPO on AIFM/Heading-v1 (shipped config: gSDE, CAPS smoothness; 1 M steps), then its report vs the PID
	$(TRAIN_CMD)
	$(EVAL_CMD)

print-%: # the value of a variable (tools/measure_make_train.sh reads TRAIN_CMD, EVAL_CMD)
	@echo '$($*)'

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
