# pr2_perception: `make demo` and `make test` do all set-up on a fresh Debian 12/13 machine.
SHELL := /bin/bash
WS    := .ws
VENV  := .venv
PKG_FILES := package.xml CMakeLists.txt setup.py $(wildcard msg/*.msg srv/*.srv cfg/*.cfg scripts/* test/integration/*.test) \
             src/pr2_perception/perception/config.py

.PHONY: all setup build demo pipeline-demo test unit bench clean help

help:
	@echo "make demo   - install what is missing, build, train if no model, run scenes 1-3 through ROS, score them"
	@echo "             (MODEL=, MODELS_DIR=, CAPTURES=, SCENES=, RESULTS=)"
	@echo "make pipeline-demo - the pipeline alone on a synthetic tabletop frame"
	@echo "make test   - install what is missing, build, run every test (unit + rostest)"
	@echo "make bench  - the whole perception callback per backend and resolution (bench/callback_bench.py)"
	@echo "make setup  - only install dependencies (apt, venv);  make build - only build the workspace"

setup:
	@bash tools/setup.sh

$(WS)/devel/.built: $(PKG_FILES) | setup
	@bash tools/build.sh
	@touch $@

build: setup $(WS)/devel/.built

demo: build
	@bash tools/demo.sh

# the foundation's demo: the pipeline alone on a synthetic frame, no simulator or ROS
pipeline-demo: build
	@source tools/env.sh && python3 scripts/run_pipeline $(DEMO_ARGS)

test: build
	@bash tools/run_tests.sh $(TEST_ARGS)

unit: build
	@bash tools/run_tests.sh test/unit $(TEST_ARGS)

bench: build
	@source tools/env.sh && OMP_NUM_THREADS=1 python3 bench/callback_bench.py $(BENCH_ARGS)

clean:
	rm -rf $(WS) results
