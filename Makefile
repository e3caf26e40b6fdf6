# tland: the two commands a newcomer needs are `make demo` and `make test`.
# Both do all set-up on a fresh machine (virtualenv, Python packages, Debian packages when root,
# the firmware build), so a clean clone needs nothing else.
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
TLAND := $(VENV)/bin/tland
# pip's own output (progress, deprecation notices of the build back-ends) goes to a log, shown
# only when the install fails: make demo prints its own progress lines and then the demo's.
PIP_LOG := $(VENV)/pip-install.log
PIP_QUIET := PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_WARN_SCRIPT_LOCATION=1 PYTHONWARNINGS=ignore
FW_BUILD := build/fw
FW_CROSS := build/fw-cross
# Debian packages the tests need: clang (libFuzzer), the Cortex-M cross compiler, mbpoll (an
# independent Modbus master), Chromium for the browser tests, openssl for the TLS test certificates;
# for the real-autopilot flights (../shared/sitl): unshare and ip for their private network
# namespaces, xz to unpack PX4 SIH, bc for its start-up script's speed factor.
DEB_PACKAGES := clang libclang-rt-14-dev gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm mbpoll chromium openssl postgresql \
                util-linux iproute2 xz-utils bc
FUZZ_SECONDS ?= 60

.PHONY: help setup system-deps venv firmware firmware-test firmware-fuzz firmware-cross \
        protocol-check check-layout pytest test demo clean

help:
	@echo "make demo          - set up, then run the whole system on simulated hardware"
	@echo "make test          - set up, then run every test (layers, C, fuzz, cross build, pytest)"
	@echo "make check-layout  - print who imports whom; fails when a layer imports one above it"
	@echo "make clean         - remove build outputs (keeps .venv)"

setup: system-deps venv

# Installs only what is missing; apt-get update runs at most once per call.
system-deps:
	@missing=""; for p in $(DEB_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "== installing Debian packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing >/dev/null; \
	  else echo "== missing Debian packages (not root, install by hand):$$missing"; fi; \
	fi

# setup.py builds the detector's native kernels (onboard/detect/_native/*.c) into the tree.
$(VENV)/.installed: pyproject.toml setup.py $(wildcard onboard/detect/_native/*.c)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@echo "== installing tland and its Python packages into $(VENV) (log: $(PIP_LOG))"
	@$(PIP_QUIET) $(PIP) install -q --upgrade pip >$(PIP_LOG) 2>&1 || { tail -n 40 $(PIP_LOG); exit 1; }
	@$(PIP_QUIET) $(PIP) install -q -e '.[dev]' >>$(PIP_LOG) 2>&1 || { tail -n 40 $(PIP_LOG); exit 1; }
	@touch $@

venv: $(VENV)/.installed

# ---- firmware (pad_firmware/, C11 + CMake) ---------------------------------------------------
# Host build with ASan+UBSan; clang when present (it also builds the libFuzzer target), else cc.
# The compiler is looked up when the recipe runs, after system-deps has installed clang (a
# $(shell ...) here would be evaluated when make reads this file, before that). A build dir
# configured with another compiler is configured afresh: the compiler and the options derived
# from it (PADFW_FUZZ) are cached by CMake.
# Long fuzz run: make firmware-fuzz FUZZ_SECONDS=3600 (log in $(FW_BUILD)/fuzz.log).
firmware: system-deps
	@cc="$$(command -v clang || command -v cc || true)"; \
	if [ -z "$$cc" ]; then echo "error: no C compiler (clang or cc) on PATH" >&2; exit 1; fi; \
	cached="$$(sed -n 's/^CMAKE_C_COMPILER:[A-Z]*=//p' $(FW_BUILD)/CMakeCache.txt 2>/dev/null || true)"; \
	if [ -n "$$cached" ] && [ "$$cached" != "$$cc" ]; then \
	  echo "== $(FW_BUILD) was configured with $$cached: configuring afresh with $$cc"; \
	  rm -rf $(FW_BUILD)/CMakeCache.txt $(FW_BUILD)/CMakeFiles; \
	fi; \
	cmake -S pad_firmware -B $(FW_BUILD) -DCMAKE_BUILD_TYPE=Debug -DPADFW_SANITIZE=ON -DCMAKE_C_COMPILER="$$cc" >/dev/null; \
	cmake --build $(FW_BUILD) -j2 >/dev/null; \
	echo "== firmware built in $(FW_BUILD) with $$cc"

firmware-test: firmware
	@ctest --test-dir $(FW_BUILD) --output-on-failure

# make test fails here, rather than skipping the fuzz run, when set-up left no clang behind.
firmware-fuzz: firmware
	@if [ ! -x $(FW_BUILD)/fuzz_modbus ]; then \
	  echo "error: no fuzz target ($(FW_BUILD)/fuzz_modbus): it needs clang with libFuzzer" \
	       "(Debian: clang libclang-rt-14-dev; make system-deps installs them when run as root)" >&2; \
	  exit 1; \
	fi
	@mkdir -p $(FW_BUILD)/fuzz-corpus
	@echo "== fuzzing the Modbus frame handler for $(FUZZ_SECONDS) s"
	@$(FW_BUILD)/fuzz_modbus -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 -artifact_prefix=$(FW_BUILD)/ \
	    $(FW_BUILD)/fuzz-corpus pad_firmware/tests/fuzz_seeds > $(FW_BUILD)/fuzz.log 2>&1 || { tail -n 40 $(FW_BUILD)/fuzz.log; exit 1; }
	@grep -E "stat::number_of_executed_units|stat::peak_rss_mb" $(FW_BUILD)/fuzz.log

firmware-cross: system-deps
	@if ! command -v arm-none-eabi-gcc >/dev/null; then \
	  echo "error: no Cortex-M cross compiler (arm-none-eabi-gcc)" \
	       "(Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi; make system-deps installs them when run as root)" >&2; \
	  exit 1; \
	fi
	@cmake -S pad_firmware -B $(FW_CROSS) -DCMAKE_TOOLCHAIN_FILE=cross/cortex-m0plus.cmake -DCMAKE_BUILD_TYPE=MinSizeRel >/dev/null
	@cmake --build $(FW_CROSS) -j2 >/dev/null
	@cmake --build $(FW_CROSS) --target padfw_size | grep -v -E "^\[|Built target|pad firmware core on|make\[|Leaving|Entering"

# ---- Python ----------------------------------------------------------------------------------
protocol-check: venv
	@$(TLAND) protocol regmap --check

# Standard library only, so it runs before (and without) the set-up.
check-layout:
	@$(PYTHON) -m tland.layout

pytest: venv firmware
	@$(PY) -m pytest -q --durations=40

test: check-layout setup protocol-check firmware-test firmware-fuzz firmware-cross pytest

demo: setup firmware
	@$(TLAND) demo

clean:
	rm -rf build out artifacts onboard/detect/_*.so
