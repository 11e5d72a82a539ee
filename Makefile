# aifm — make targets (run `make help`)
SHELL := /bin/bash
CARGO ?= cargo
RUNS  ?= runs

.PHONY: help test lint fmt bench demo golden clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-8s %s\n", $$1, $$2}'

lint: ## rustfmt check and clippy with warnings as errors
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets -- -D warnings

test: lint ## lint, then every Rust test (release build: the physics tests run long cycles)
	$(CARGO) test --workspace --release

fmt: ## format the code
	$(CARGO) fmt --all

bench: ## criterion benchmarks of the core (figures quoted in the README)
	$(CARGO) bench -p aifm-core --bench core -- --noplot

demo: ## the seed paper's tethered study, written under runs/tethered/
	$(CARGO) build --release -p aifm-core --bin aifm-sim
	mkdir -p $(RUNS)/tethered
	./target/release/aifm-sim tethered --offsets=-5,0,5 --speed 5 --frequency 4 \
	    --csv $(RUNS)/tethered/constant_speed --json > $(RUNS)/tethered/constant_speed.json
	./target/release/aifm-sim tethered --offsets=-5,0,5 --speed 5 --throttle 0.5424 \
	    --csv $(RUNS)/tethered/motor --json > $(RUNS)/tethered/motor.json
	./target/release/aifm-sim tethered --offsets=-5,0,5 --speed 5 --frequency 4
	./target/release/aifm-sim tethered --offsets=-5,0,5 --speed 5 --throttle 0.5424
	@echo "CSV and JSON written under $(RUNS)/tethered/"

golden: ## regenerate the golden digests (commit them with a reason)
	AIFM_BLESS=1 $(CARGO) test --release -p aifm-core --test golden

clean:
	$(CARGO) clean
