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
FW_BUILD := build/fw
FW_CROSS := build/fw-cross
# Debian packages the tests need: clang (libFuzzer), the Cortex-M cross compiler, mbpoll (an
# independent Modbus master), Chromium for the browser tests, openssl for the TLS test certificates.
DEB_PACKAGES := clang libclang-rt-14-dev gcc-arm-none-eabi libnewlib-arm-none-eabi mbpoll chromium openssl
FUZZ_SECONDS ?= 60

.PHONY: help setup system-deps venv firmware firmware-test firmware-fuzz firmware-cross \
        protocol-check pytest test demo clean

help:
	@echo "make demo   - set up, then run the whole system on simulated hardware"
	@echo "make test   - set up, then run every test (C, fuzz, cross build, pytest)"
	@echo "make clean  - remove build outputs (keeps .venv)"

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
	@echo "== installing tland and its Python packages into $(VENV)"
	@$(PIP) install -q --upgrade pip >/dev/null
	@$(PIP) install -q -e '.[dev]'
	@touch $@

venv: $(VENV)/.installed

# ---- firmware (pad_firmware/, C11 + CMake) ---------------------------------------------------
# Host build with ASan+UBSan; clang when present (it also builds the libFuzzer target).
# Long fuzz run: make firmware-fuzz FUZZ_SECONDS=3600 (log in $(FW_BUILD)/fuzz.log).
FW_CC := $(shell command -v clang >/dev/null 2>&1 && echo -DCMAKE_C_COMPILER=clang)
firmware: system-deps
	@cmake -S pad_firmware -B $(FW_BUILD) -DCMAKE_BUILD_TYPE=Debug -DPADFW_SANITIZE=ON $(FW_CC) >/dev/null
	@cmake --build $(FW_BUILD) -j2 >/dev/null
	@echo "== firmware built in $(FW_BUILD)"

firmware-test: firmware
	@ctest --test-dir $(FW_BUILD) --output-on-failure

firmware-fuzz: firmware
	@if [ -x $(FW_BUILD)/fuzz_modbus ]; then \
	  mkdir -p $(FW_BUILD)/fuzz-corpus; \
	  echo "== fuzzing the Modbus frame handler for $(FUZZ_SECONDS) s"; \
	  $(FW_BUILD)/fuzz_modbus -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 -artifact_prefix=$(FW_BUILD)/ \
	    $(FW_BUILD)/fuzz-corpus pad_firmware/tests/fuzz_seeds > $(FW_BUILD)/fuzz.log 2>&1 || { tail -n 40 $(FW_BUILD)/fuzz.log; exit 1; }; \
	  grep -E "stat::number_of_executed_units|stat::peak_rss_mb" $(FW_BUILD)/fuzz.log; \
	else echo "== no fuzz target built (needs clang)"; fi

firmware-cross: system-deps
	@cmake -S pad_firmware -B $(FW_CROSS) -DCMAKE_TOOLCHAIN_FILE=cross/cortex-m0plus.cmake -DCMAKE_BUILD_TYPE=MinSizeRel >/dev/null
	@cmake --build $(FW_CROSS) -j2 >/dev/null
	@cmake --build $(FW_CROSS) --target padfw_size | grep -v -E "^\[|Built target|pad firmware core on|make\[|Leaving|Entering"

# ---- Python ----------------------------------------------------------------------------------
protocol-check: venv
	@$(TLAND) protocol regmap --check

pytest: venv firmware
	@$(PY) -m pytest -q

test: setup protocol-check firmware-test firmware-fuzz firmware-cross pytest

demo: setup firmware
	@$(TLAND) demo

clean:
	rm -rf build out artifacts onboard/detect/_*.so
