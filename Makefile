# The two entry points of the README; each one sets everything up first (idempotent, quick when done already).
.PHONY: setup demo test bench

setup:
	bash scripts/setup_env.sh

demo: setup
	bash recipes/detach_metaworld.sh

test: setup
	bash scripts/run_tests.sh

bench: setup
	bash bench/run_all.sh
