# The book and its tests. Needs GNU make and Python 3.11 (python3 as a fallback); everything else is
# installed into .venv from requirements.txt on first use.
#
#   make book       build the book into _build/html (fails on any Sphinx warning)
#   make test       the whole suite: ruff, import-linter (the wings, README "Layout"), unit tests,
#                   nbval, the same kernel-sensitive tests and notebooks under forced lower kernels
#                   (make kernels), the book build, the browser checks (installs Debian's chromium
#                   first when /usr/bin/chromium is missing)
#   make notebooks  re-execute every notebook in notebooks/ in place (fresh kernel, no timing data in
#                   the notebooks) and rewrite the execution-status page book/execution_status.md
#                   (+ .json); NOTEBOOKS="notebooks/02_channel.ipynb ..." runs only those

SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := help

SYSTEM_PYTHON := $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
PYTHON := $(BIN)/python
# Written after a successful install; newer requirements or project metadata trigger a reinstall.
INSTALLED := $(VENV)/.installed

# The browser the browser checks drive (Playwright, Debian's package); `make browser` installs it.
CHROMIUM ?= /usr/bin/chromium
APT_GET ?= apt-get

BOOK_HTML := _build/html
JB_FLAGS := -W -n --keep-going
# The same hash seed as scripts/execute_notebooks.py gives its kernels, so nbval reruns match.
export PYTHONHASHSEED := 0
export PYDEVD_DISABLE_FILE_VALIDATION := 1
# The pytest steps run on every core (pytest-xdist); --dist loadfile keeps each file, so each notebook,
# on one worker, which nbval needs (its cells run in order in one kernel).
PYTEST_WORKERS ?= auto
XDIST_FLAGS := -n $(PYTEST_WORKERS) --dist loadfile
NBVAL_FLAGS := --nbval --nbval-current-env --nbval-cell-timeout=1800 \
	--nbval-sanitize-with notebooks/nbval_sanitize.cfg -p no:cacheprovider

.PHONY: help venv browser book test lint unit nbval kernels book-check lab lab-check notebooks clean

help:
	@echo "make book       build the book into $(BOOK_HTML) (warnings are errors)"
	@echo "make test       ruff + import-linter + unit tests + nbval + forced kernels + book build + browser checks"
	@echo "make notebooks  re-execute every notebook in notebooks/ in place and rewrite the"
	@echo "                execution-status page (NOTEBOOKS=\"notebooks/NN_x.ipynb ...\": only those)"
	@echo "make lab        JupyterLab on notebooks/ with the project's kernel (LAB_PORT=8888 LAB_IP=localhost)"
	@echo "make clean      remove _build"

$(PYTHON):
	$(SYSTEM_PYTHON) -m venv $(VENV)

$(INSTALLED): requirements.txt pyproject.toml | $(PYTHON)
	$(PYTHON) -m pip install -r requirements.txt
	$(PYTHON) -m ipykernel install --sys-prefix --name python3 --display-name "Python 3 (ipykernel)"
	touch $@

venv: $(INSTALLED)

# Debian's chromium for the browser checks, installed with apt-get when missing (needs root, or sudo
# without a password). Where it cannot be installed, one line says what to run, and make stops.
browser:
	@if [ -x "$(CHROMIUM)" ]; then exit 0; fi; \
	if [ "$$(id -u)" -eq 0 ]; then sudo=""; \
	elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then sudo="sudo"; \
	else sudo="none"; fi; \
	if ! command -v $(APT_GET) >/dev/null 2>&1; then why="there is no apt-get"; \
	elif [ "$$sudo" = none ]; then why="this user is not root and has no password-less sudo"; \
	else why=""; fi; \
	if [ -n "$$why" ]; then \
		echo "make: the browser checks need Chromium at $(CHROMIUM), and $$why to install it: run 'sudo apt-get install -y chromium' (Debian's package) and then 'make test' again" >&2; \
		exit 1; \
	fi; \
	echo "=== installing Debian's chromium for the browser checks ==="; \
	export DEBIAN_FRONTEND=noninteractive; \
	$$sudo $(APT_GET) update -qq; \
	$$sudo $(APT_GET) install -y -qq chromium >/dev/null; \
	test -x "$(CHROMIUM)" || { echo "make: apt-get installed chromium, but $(CHROMIUM) is still missing" >&2; exit 1; }

book: $(INSTALLED)
	$(BIN)/jupyter-book build . $(JB_FLAGS) --all

# Also rewrites book/execution_status.json and .md (times, training, machine, versions); the
# entries of notebooks not run are kept.
notebooks: $(INSTALLED)
	$(PYTHON) scripts/execute_notebooks.py $(NOTEBOOKS)

lint: $(INSTALLED)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

# Unit tests: everything in tests/. tests/test_book.py skips itself here (MCS_BOOK_HTML is unset).
unit: $(INSTALLED)
	$(BIN)/pytest $(XDIST_FLAGS) tests

nbval: $(INSTALLED)
	$(BIN)/pytest $(XDIST_FLAGS) $(NBVAL_FLAGS) notebooks

# The kernel-sensitive tests and every notebook again with torch, MKL, oneDNN and NumPy forced to each lower
# kernel level (mcs.core.machine.FORCED_ENVIRONMENTS; `python -m mcs kernels --force LEVEL` prints the variables),
# so that a run on any CPU checks the comparisons of mcs.core.kernels on kernels other than its own. A level
# that runs the kernels make unit and make nbval ran (avx2 on a CPU without AVX-512) is left to them.
KERNEL_LEVELS ?= avx2 default
KERNEL_TESTS := tests/test_kernels.py tests/test_committed_results.py tests/test_reproduce.py tests/test_speed_paths.py
kernels: $(INSTALLED)
	@for level in $(KERNEL_LEVELS); do \
		forced="$$($(PYTHON) -m mcs kernels --force $$level --only-if-other)"; \
		if [ -z "$$forced" ]; then echo "--- $$level: the kernels make unit and make nbval ran already"; continue; fi; \
		echo "--- kernels forced to $$level: $$forced"; \
		env $$forced $(BIN)/pytest $(XDIST_FLAGS) $(KERNEL_TESTS) -p no:cacheprovider; \
		env $$forced $(BIN)/pytest $(XDIST_FLAGS) $(NBVAL_FLAGS) notebooks; \
	done

# The browser check of the built HTML and the checks of its API reference; it needs `make book` first
# (make test runs them in order).
book-check: $(INSTALLED) browser
	MCS_BOOK_HTML=$(BOOK_HTML) $(BIN)/pytest -n $(PYTEST_WORKERS) tests/test_book.py tests/test_api_reference.py \
		-p no:cacheprovider

# JupyterLab on notebooks/, for the explorers live (in class): the kernel is .venv's python3 (environment
# kernels before the user's). LAB_IP/LAB_PORT say where it listens (LAB_IP=0.0.0.0: other machines too);
# the token stays on, and the URL to open, token included, is printed at start. Ctrl-C stops it.
LAB_IP ?= localhost
LAB_PORT ?= 8888
LAB_FLAGS ?=
lab: $(INSTALLED)
	JUPYTER_PREFER_ENV_PATH=1 $(BIN)/jupyter-lab --ServerApp.root_dir=notebooks --ServerApp.ip=$(LAB_IP) \
		--ServerApp.port=$(LAB_PORT) $(if $(filter 0,$(shell id -u)),--allow-root) $(LAB_FLAGS)

# The live check of the explorers: JupyterLab from .venv on a temporary copy of notebooks/, driven by
# Chromium; sliders are moved and the explorers' numbers compared with mcs. Screenshots: _build/screenshots/lab/
lab-check: $(INSTALLED) browser
	MCS_LAB_TEST=1 $(BIN)/pytest tests/test_lab.py -p no:cacheprovider

test: $(INSTALLED)
	@start=$$(date +%s); \
	for step in browser lint unit nbval kernels book book-check lab-check; do \
		echo "=== make $$step ==="; \
		step_start=$$(date +%s); \
		$(MAKE) --no-print-directory $$step; \
		echo "=== make $$step: passed in $$(( $$(date +%s) - step_start )) s ==="; \
	done; \
	echo "=== make test: all steps passed in $$(( $$(date +%s) - start )) s ==="

clean:
	rm -rf _build
