# Blender-side build of CamPlace; see docs/blender_infra.md.
#
# Use on its own (`make -f mk/blender.mk extension`) or `include mk/blender.mk` from the
# top-level Makefile.  Every path and version is a variable that can be overridden on the
# command line, e.g. `make -f mk/blender.mk extension EXT_DIST=/tmp/dist`.
#
# Targets:
#   blender-wheels      fetch/verify the bundled wheels (wheels/) and sync blender_manifest.toml
#   bpy-venv            $(BPY_VENV): Python 3.11 + bpy + pytest + the bundled wheels (linux, cp311)
#   extension           one zip per platform in $(EXT_DIST)/, each validated
#   test-blender        tier 1: build the zips, then pytest tests/blender inside the bpy module
#   blender-chroot      provision the Debian trixie chroot with a real Blender 4.3 ($(CAMPLACE_CHROOT))
#   blender-real-check  tier 2: install the linux zip into real Blender, GUI screenshot
#   clean-blender       remove $(EXT_DIST) (wheels/, the venv and the chroot are caches and kept)

BLENDER_MK_DIR := $(patsubst %/,%,$(dir $(lastword $(MAKEFILE_LIST))))
CAMPLACE_ROOT  ?= $(abspath $(BLENDER_MK_DIR)/..)

PYTHON             ?= python3
BPY_BASE_PYTHON    ?= python3.11
BPY_VENV           ?= $(CAMPLACE_ROOT)/.venv-bpy
BPY_VERSION        ?= 5.0.1
BPY_SERIES         ?= 5.0
BPY_NUMPY_VERSION  ?= 1.26.4
BPY_PYTEST_VERSION ?= 9.2.0
EXT_DIST           ?= $(CAMPLACE_ROOT)/dist
EXT_ID             ?= camplace
EXT_VERSION        ?= $(shell sed -n 's/^version *= *"\(.*\)"/\1/p' $(CAMPLACE_ROOT)/blender_manifest.toml)
EXT_PLATFORMS      ?= linux_x64 windows_x64 macos_arm64 macos_x64
CAMPLACE_CHROOT    ?= /var/cache/camplace/trixie
export CAMPLACE_CHROOT

BPY_SITE     = $(BPY_VENV)/lib/python3.11/site-packages
BLENDER_EXT ?= $(BPY_SITE)/bpy/$(BPY_SERIES)/scripts/addons_core/bl_pkg/cli/blender_ext.py
BPY_STAMP    = $(BPY_VENV)/.camplace-bpy-venv
EXT_ZIPS     = $(foreach p,$(EXT_PLATFORMS),$(EXT_DIST)/$(EXT_ID)-$(EXT_VERSION)-$(p).zip)

.PHONY: blender-wheels bpy-venv extension test-blender blender-chroot blender-real-check clean-blender

blender-wheels:
	$(PYTHON) $(CAMPLACE_ROOT)/scripts/fetch_wheels.py

# The venv is rebuilt when the wheel lock or BPY_SPEC (recorded in the stamp) changes.  numpy
# is the one bpy pulls (checked); the bundled wheels go in with --no-deps, as Blender installs them.
BPY_SPEC = $(BPY_BASE_PYTHON) bpy==$(BPY_VERSION) numpy==$(BPY_NUMPY_VERSION) pytest==$(BPY_PYTEST_VERSION)
ifneq ($(BPY_SPEC),$(shell cat $(BPY_STAMP) 2>/dev/null))
.PHONY: $(BPY_STAMP)
endif

bpy-venv: $(BPY_STAMP)

$(BPY_STAMP): $(CAMPLACE_ROOT)/scripts/wheels.lock.json | blender-wheels
	rm -rf $(BPY_VENV)
	$(BPY_BASE_PYTHON) -m venv $(BPY_VENV)
	$(BPY_VENV)/bin/python -m pip install --quiet --disable-pip-version-check \
	    bpy==$(BPY_VERSION) numpy==$(BPY_NUMPY_VERSION) pytest==$(BPY_PYTEST_VERSION)
	$(BPY_VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --no-index \
	    $$($(PYTHON) $(CAMPLACE_ROOT)/scripts/fetch_wheels.py --list linux-x64 3.11)
	$(BPY_VENV)/bin/python -c "import numpy, bpy, trimesh, embreex, yourdfpy; \
	    assert numpy.__version__ == '$(BPY_NUMPY_VERSION)', numpy.__version__; \
	    print('bpy-venv:', bpy.app.version_string, 'numpy', numpy.__version__, 'trimesh', trimesh.__version__)"
	echo '$(BPY_SPEC)' >$@

extension: blender-wheels $(BPY_STAMP)
	mkdir -p $(EXT_DIST)
	rm -f $(EXT_DIST)/$(EXT_ID)-*.zip
	cd $(CAMPLACE_ROOT) && $(BPY_VENV)/bin/python $(BLENDER_EXT) build \
	    --source-dir . --output-dir $(EXT_DIST) --split-platforms
	@for z in $(EXT_ZIPS); do \
	    test -f $$z || { echo "missing $$z" >&2; exit 1; }; \
	    $(BPY_VENV)/bin/python $(BLENDER_EXT) validate $$z || exit 1; \
	done
	@ls -l $(EXT_ZIPS)

test-blender: extension
	cd $(CAMPLACE_ROOT) && $(BPY_VENV)/bin/python -m pytest tests/blender

blender-chroot:
	$(CAMPLACE_ROOT)/scripts/provision_blender_chroot.sh

blender-real-check: blender-chroot extension
	$(CAMPLACE_ROOT)/scripts/real_blender_check.sh $(EXT_DIST)/$(EXT_ID)-$(EXT_VERSION)-linux_x64.zip

clean-blender:
	rm -rf $(EXT_DIST)
