# CamPlace — the README's two commands are `make demo` (plan the sample UR3 cell) and
# `make test` (every test tier). Each sets up what it needs on a fresh machine.

PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.camplace-installed
OUT    ?= out/ur3_cell

.PHONY: all venv demo test test-core bench clean

all: test

venv: $(STAMP)

# Rebuilt when the project's dependencies change.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(PY) sample_scenes/ur3_cell/demo.py --out $(OUT)

test-core: $(STAMP)
	$(PY) -m pytest tests --ignore=tests/blender

bench: $(STAMP)
	$(PY) benchmarks/run.py

include mk/blender.mk

.PHONY: blender-real-addon-check
blender-real-addon-check: blender-chroot extension
	tests/blender/real_addon_check.sh

# Core + CLI + UR3 cell, the add-on in the bpy module (Blender 5.0.1), and a real
# Blender 4.3 binary in a Debian trixie chroot (needs root; cached in /var/cache/camplace).
test: test-core test-blender blender-real-check blender-real-addon-check

clean: clean-blender
	rm -rf out
