# The two README commands: `make run` (install, build, run the main job) and `make test`.
.PHONY: deps build run test bench

deps:
	bash scripts/install-deps.sh

build: deps
	cargo build --release --locked

# The default main job: collect a pointmaze-umaze dataset with D4RL's procedure and summarise it.
run: build
	./target/release/tempdata quickstart

# Optimised test build: simulation code is 10-50x slower unoptimised.
test: deps
	cargo test --release --locked

bench: build
	./target/release/tempdata bench env --seconds 2
