#!/usr/bin/env bash
# Live coverage in the real Blender 4.3 GUI (the chroot of scripts/provision_blender_chroot.sh),
# typed with xdotool under Xvfb: scripts/live_gui.py has the steps and the checks.
#
#   scripts/live_gui.sh [ZIP]   (needs root; default dist/camplace-<version>-linux_x64.zip)
#
# Inside the chroot (one temporary HOME): install the zip, save the factory scene as
# OUT/live.blend, start `Xvfb :95 -screen 0 1600x1000x24` and run the sequence on
# $CAMPLACE_LIVE_CELL (default tests/data/arm2_cell.toml: ~40 s here).  Fails on a failed check,
# a crash, or a Traceback in a Blender log.  Output: $OUT_DIR (default out/live_gui/): logs,
# steps.json, 01_live_before.png, 02_live_after.png.
#   CAMPLACE_LIVE_CELL  another cell, e.g. sample_scenes/ur3_cell/cell.toml (its URDF meshes are
#                       found in the project venv's example-robot-data through ROS_PACKAGE_PATH)
set -euo pipefail

BC_NAME=live_gui
source "$(dirname "${BASH_SOURCE[0]}")/blender_common.sh"
REPO="$CAMPLACE_REPO"
CELL="${CAMPLACE_LIVE_CELL:-tests/data/arm2_cell.toml}"
DISPLAY_NUM=95

if [[ "${1:-}" != "--inside" ]]; then
    bc_host_setup "$REPO/out/live_gui" "${1:-}"
    rm -rf "${BC_OUT:?}"/*
    start=$(date +%s)
    CAMPLACE_LIVE_CELL="$CELL" bc_in_chroot bash /repo/scripts/live_gui.sh --inside "$(bc_in_repo "$BC_ZIP")" "$(bc_in_repo "$BC_OUT")"
    echo "live_gui: OK in $(( $(date +%s) - start )) s; screenshots in ${BC_OUT#"$REPO"/}/"
    exit 0
fi

# ---- inside the chroot (cwd /repo, HOME a fresh temporary folder) ----
zip="$2"
o="$3"
bc_step "1/3 install $zip ($(blender --version 2>/dev/null | head -n1))"
bc_install "$zip" "$o/install.log"
bc_step "2/3 the factory scene saved as live.blend"
timeout 120 blender -b --python-expr "import bpy; bpy.ops.wm.save_as_mainfile(filepath='$o/live.blend')" \
    >"$o/factory.log" 2>&1 || bc_fail "saving the factory scene" "$o/factory.log"
bc_step "3/3 the live-coverage sequence under Xvfb :$DISPLAY_NUM on $CELL"
bc_xvfb "$DISPLAY_NUM" 1600x1000 "$o/xvfb.log"
rc=0
ROS_PACKAGE_PATH=/repo/.venv/lib/python3.11/site-packages/cmeel.prefix/share \
    timeout 900 python3 /repo/scripts/live_gui.py "$o" "/repo/$CELL" || rc=$?
[[ $rc -eq 0 ]] || bc_fail "the live-coverage sequence (exit $rc)" "$o/gui.log"
if grep -n 'Traceback' "$o"/*.log; then
    bc_fail "a Blender log has a Traceback (above)"
fi
bc_step "logs clean"
