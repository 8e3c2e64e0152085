#!/usr/bin/env bash
# The UR3 sample planned in the real Blender GUI (Blender 4.3.2 in the chroot of
# scripts/provision_blender_chroot.sh): a screenshot of what a user sees, for the docs.
# Not part of `make test`.
#
#   scripts/ur3_gui_screenshot.sh [ZIP]     (default: dist/camplace-<version>-linux_x64.zip)
#
# Steps, all in one chroot session (one temporary HOME):
#   1. blender -b --command extension install-file -r user_default -e ZIP
#   2. blender -b --command camplace import-cell sample_scenes/ur3_cell/cell.toml --save ur3.blend
#      (ROS_PACKAGE_PATH: the project venv's cmeel.prefix/share, where the URDF's package:// meshes lie)
#   3. blender -b ur3.blend --command camplace plan --max-cameras 3 --out plan --save ur3_planned.blend
#   4. the GUI under `Xvfb :97 -screen 0 1600x1000x24` on ur3_planned.blend with
#      scripts/ur3_gui_view.py (importance computed by the modal operator, a mid-cycle frame, the
#      view framed on the workspace and cameras, the sidebar on the CamPlace tab); once it prints
#      UR3_GUI_READY, `xwd -root -silent | convert xwd:- shot.png`
#   5. fails when a Blender log has "Traceback"
#      and when the screenshot is not 1600x1000 or blank
# Output: $OUT_DIR (default out/ur3_gui/): logs, ur3.blend, ur3_planned.blend, plan/, gui_ready.json, shot.png.
# Nothing tracked is written; `make docs-images` copies shot.png to docs/images/blender_ur3_plan.png.
#   CAMPLACE_CHROOT   chroot directory (default /var/cache/camplace/trixie)
set -euo pipefail

BC_NAME=ur3_gui
source "$(dirname "${BASH_SOURCE[0]}")/blender_common.sh"
REPO="$CAMPLACE_REPO"
DISPLAY_NUM=97

if [[ "${1:-}" != "--inside" ]]; then
    # ---- on the host ----
    [[ -d "$REPO/.venv/lib/python3.11/site-packages/cmeel.prefix/share/example-robot-data" ]] || \
        bc_fail "the project venv .venv (with example-robot-data) is missing; run make venv"
    bc_host_setup "$REPO/out/ur3_gui" "${1:-}"
    rm -rf "$BC_OUT"/*.log "$BC_OUT"/*.json "$BC_OUT"/*.blend "$BC_OUT"/shot.png "$BC_OUT"/screenshot.done "$BC_OUT"/plan
    start=$(date +%s)
    bc_in_chroot bash /repo/scripts/ur3_gui_screenshot.sh --inside "$(bc_in_repo "$BC_ZIP")" "$(bc_in_repo "$BC_OUT")"
    echo "ur3_gui_screenshot: OK in $(( $(date +%s) - start )) s; screenshot ${BC_OUT#"$REPO"/}/shot.png"
    exit 0
fi

# ---- inside the chroot (cwd /repo, HOME and TMPDIR a fresh temporary folder) ----
zip="$2"
out="$3"
work="$out"   # the .blend files stay there for a look afterwards
step() { bc_step "$@"; }
fail() { bc_fail "$@"; }

step "1/4 install $zip ($(blender --version 2>/dev/null | head -n1))"
bc_install "$zip" "$out/install.log"

step "2/4 import-cell sample_scenes/ur3_cell/cell.toml"
ROS_PACKAGE_PATH=/repo/.venv/lib/python3.11/site-packages/cmeel.prefix/share \
    timeout 300 blender -b --command camplace import-cell /repo/sample_scenes/ur3_cell/cell.toml \
    --save "$work/ur3.blend" >"$out/import.log" 2>&1 || fail "import-cell" "$out/import.log"

step "3/4 plan --max-cameras 3 (about a minute)"
timeout 600 blender -b "$work/ur3.blend" --command camplace plan --max-cameras 3 --out "$out/plan" \
    --save "$work/ur3_planned.blend" >"$out/plan.log" 2>&1 || fail "plan" "$out/plan.log"
[[ -f "$out/plan/plan.json" && -f "$work/ur3_planned.blend" ]] || fail "plan outputs" "$out/plan.log"

step "4/4 GUI under Xvfb :$DISPLAY_NUM, importance + CamPlace tab, screenshot"
bc_xvfb "$DISPLAY_NUM" 1600x1000 "$out/xvfb.log"
ready="$out/gui_ready.json"
done_flag="$out/screenshot.done"
# --enable-event-simulate: Blender < 5.0 can only switch sidebar tabs by (simulated) input.
bc_spawn timeout 400 blender "$work/ur3_planned.blend" --window-geometry 0 0 1600 1000 --enable-event-simulate \
    --python /repo/scripts/ur3_gui_view.py -- "$ready" "$done_flag" >"$out/gui.log" 2>&1
blender_pid=$BC_PID
for _ in $(seq 3600); do
    grep -q '^UR3_GUI_READY' "$out/gui.log" 2>/dev/null && [[ -f "$ready" ]] && break
    kill -0 "$blender_pid" 2>/dev/null || break
    sleep 0.1
done
[[ -f "$ready" ]] || fail "the GUI did not get ready" "$out/gui.log"
bc_screenshot "$out/shot.png"
touch "$done_flag"
gui_rc=0
wait "$blender_pid" || gui_rc=$?
[[ $gui_rc -eq 0 ]] || fail "Blender GUI exited with $gui_rc" "$out/gui.log"
step "   $(python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print("frame", d["frame"], "cameras", d["cameras"], "coverage %.2f%%" % (100 * d["coverage"]))' "$ready")"
bc_check_image "$out/shot.png" 1600 1000

if grep -n 'Traceback' "$out"/*.log; then
    step "FAIL: a Blender log has a Traceback (above)"
    exit 1
fi
step "logs clean"
