#!/usr/bin/env bash
# A designer's session in the real Blender 4.3 GUI (the chroot of
# scripts/provision_blender_chroot.sh), typed with xdotool under Xvfb:
# scripts/designer_sequence.py has the steps and the checks.
#
#   scripts/designer_sequence.sh [--only-crash] [--observe] [ZIP]   (needs root; default dist/camplace-<version>-linux_x64.zip)
#
# Inside the chroot (one temporary HOME): install the zip, save the factory scene as
# OUT/designer.blend, start `Xvfb :96 -screen 0 1600x1000x24` and run the sequence on
# tests/data/arm2_cell.toml.  Fails on a failed check, a crash, or a Traceback in a Blender log.
# Output: $OUT_DIR (default out/designer/): logs, steps.json, screenshots 0N_*.png, render_*.png.
#   CAMPLACE_CHROOT   chroot directory (default /var/cache/camplace/trixie)
set -euo pipefail

BC_NAME=designer
source "$(dirname "${BASH_SOURCE[0]}")/blender_common.sh"
REPO="$CAMPLACE_REPO"
# CAMPLACE_DESIGNER_CELL: another cell (e.g. sample_scenes/ur3_cell/cell.toml; its URDF meshes
# are looked up in the project venv's example-robot-data through ROS_PACKAGE_PATH)
CELL="${CAMPLACE_DESIGNER_CELL:-tests/data/arm2_cell.toml}"
DISPLAY_NUM=96

if [[ "${1:-}" != "--inside" ]]; then
    only=""
    while [[ "${1:-}" == --only-crash || "${1:-}" == --observe || "${1:-}" == --undo-while-running ]]; do only="$only $1"; shift; done
    bc_host_setup "$REPO/out/designer" "${1:-}"
    rm -rf "${BC_OUT:?}"/*
    start=$(date +%s)
    bc_in_chroot bash /repo/scripts/designer_sequence.sh --inside "$(bc_in_repo "$BC_ZIP")" "$(bc_in_repo "$BC_OUT")" $only
    echo "designer_sequence: OK in $(( $(date +%s) - start )) s; screenshots in ${BC_OUT#"$REPO"/}/"
    exit 0
fi

# ---- inside the chroot (cwd /repo, HOME a fresh temporary folder) ----
zip="$2"
o="$3"
only="${*:4}"
bc_step "1/3 install $zip ($(blender --version 2>/dev/null | head -n1))"
bc_install "$zip" "$o/install.log"
bc_step "2/3 the factory scene saved as designer.blend"
timeout 120 blender -b --python-expr "import bpy; bpy.ops.wm.save_as_mainfile(filepath='$o/designer.blend')" \
    >"$o/factory.log" 2>&1 || bc_fail "saving the factory scene" "$o/factory.log"
bc_step "3/3 the designer's sequence under Xvfb :$DISPLAY_NUM"
bc_xvfb "$DISPLAY_NUM" 1600x1000 "$o/xvfb.log"
rc=0
ROS_PACKAGE_PATH=/repo/.venv/lib/python3.11/site-packages/cmeel.prefix/share \
    timeout 900 python3 /repo/scripts/designer_sequence.py "$o" "/repo/$CELL" $only || rc=$?
[[ $rc -eq 0 ]] || bc_fail "the designer's sequence (exit $rc)" "$o/gui.log"
if grep -n 'Traceback' "$o"/*.log; then
    bc_fail "a Blender log has a Traceback (above)"
fi
bc_step "logs clean"
