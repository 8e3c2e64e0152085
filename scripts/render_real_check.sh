#!/usr/bin/env bash
# Presentation images, the animation, headless rendering with and without EGL, and the importance
# display in the GUI, in the real Blender 4.3 of the chroot (scripts/provision_blender_chroot.sh).
#
#   scripts/render_real_check.sh [ZIP]     (default: dist/camplace-<version>-linux_x64.zip)
#
# Inside one chroot session (one temporary HOME):
#   1. install ZIP; import-cell $CELL (default tests/data/arm2_cell.toml); plan --max-cameras $CAMERAS
#   2. render --view coverage and --view importance headless: Mesa's EGL is there, so Workbench;
#      the two images must differ
#   3. the same with libEGL.so.1 made unloadable (bind-mounted /dev/null, in a private mount
#      namespace): `render` must fall back to Cycles on the CPU and say so in one line, and
#      `render --engine workbench` must refuse with one line (exit 2) — never Blender's abort
#   4. render --animation: an MP4 (or PNG frames where the build has no FFmpeg; printed)
#   5. the GUI under Xvfb: Compute Importance by its modal operator, a mid-cycle frame, Solid
#      shading, the CamPlace tab (scripts/voxels_gui_view.py); a screenshot of the screen
#   6. fails when a log has a Traceback or "Aborted", an image is missing, wrong-sized or blank
# Output: $OUT_DIR (default out/render_real_check/): logs, *.blend, coverage.png, importance.png,
# cycles_no_egl.png, cycle.mp4 (or cycle_frames/), gui_ready.json, shot.png.
#   CELL (repository path), CAMERAS (default 2), RESOLUTION (default 960x540), FRAME (of the stills),
#   TOP_SHARE (GUI), ONLY_GUI=1 (steps 1 and 5 only: for the docs' screenshot),
#   ROS_PACKAGE_PATH (passed in for URDF cells, e.g. the UR3 sample), CAMPLACE_CHROOT.
set -euo pipefail

BC_NAME=render_real_check
source "$(dirname "${BASH_SOURCE[0]}")/blender_common.sh"
REPO="$CAMPLACE_REPO"
DISPLAY_NUM=95

if [[ "${1:-}" != "--inside" ]]; then
    bc_host_setup "$REPO/out/render_real_check" "${1:-}"
    rm -rf "$BC_OUT"/*.log "$BC_OUT"/*.png "$BC_OUT"/*.blend "$BC_OUT"/*.json "$BC_OUT"/cycle* "$BC_OUT"/plan \
        "$BC_OUT"/screenshot.done
    start=$(date +%s)
    CAMPLACE_CELL="${CELL:-tests/data/arm2_cell.toml}" CAMPLACE_CAMERAS="${CAMERAS:-2}" \
        CAMPLACE_RESOLUTION="${RESOLUTION:-960x540}" CAMPLACE_TOP_SHARE="${TOP_SHARE:-}" \
        CAMPLACE_FRAME="${FRAME:+--frame $FRAME}" CAMPLACE_ONLY_GUI="${ONLY_GUI:-}" \
        CAMPLACE_ROS_PACKAGE_PATH="${ROS_PACKAGE_PATH:+/repo/${ROS_PACKAGE_PATH#"$REPO"/}}" \
        bc_in_chroot bash /repo/scripts/render_real_check.sh --inside "$(bc_in_repo "$BC_ZIP")" "$(bc_in_repo "$BC_OUT")"
    echo "render_real_check: OK in $(( $(date +%s) - start )) s; images in ${BC_OUT#"$REPO"/}/"
    exit 0
fi

# ---- inside the chroot (cwd /repo) ----
zip="$2"
out="$3"
res="$CAMPLACE_RESOLUTION"
w="${res%x*}" h="${res#*x}"
step() { bc_step "$@"; }
fail() { bc_fail "$@"; }
render() {  # render LOG ARGS...: blender -b planned.blend --command camplace render ARGS
    local log="$1"; shift
    timeout 600 blender -b "$out/planned.blend" --command camplace render "$@" >"$log" 2>&1
}

step "1/5 install, import-cell $CAMPLACE_CELL, plan --max-cameras $CAMPLACE_CAMERAS ($(blender --version 2>/dev/null | head -n1))"
bc_install "$zip" "$out/install.log"
ROS_PACKAGE_PATH="$CAMPLACE_ROS_PACKAGE_PATH" timeout 300 blender -b --command camplace import-cell "/repo/$CAMPLACE_CELL" \
    --save "$out/cell.blend" >"$out/import.log" 2>&1 || fail "import-cell" "$out/import.log"
timeout 900 blender -b "$out/cell.blend" --command camplace plan --max-cameras "$CAMPLACE_CAMERAS" --out "$out/plan" \
    --save "$out/planned.blend" >"$out/plan.log" 2>&1 || fail "plan" "$out/plan.log"

if [[ -z "${CAMPLACE_ONLY_GUI:-}" ]]; then
step "2/5 render coverage and importance (headless, Mesa EGL present)"
for view in coverage importance; do
    t0=$(date +%s.%N)
    render "$out/render_$view.log" --view "$view" --out "$out/$view.png" --resolution "$res" $CAMPLACE_FRAME \
        || fail "render --view $view" "$out/render_$view.log"
    grep -q "image written to $out/$view.png (workbench)" "$out/render_$view.log" \
        || fail "render --view $view did not use Workbench" "$out/render_$view.log"
    step "   $view: $(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f s", b - a }')"
    bc_check_image "$out/$view.png" "$w" "$h"
done
diff_px=$(compare -metric AE -fuzz 10% "$out/coverage.png" "$out/importance.png" null: 2>&1 || true)
step "   pixels differing by more than 10 % between coverage and importance: $diff_px"
awk -v d="$diff_px" -v n="$(( w * h ))" 'BEGIN { exit !(d + 0 > 0.02 * n) }' \
    || fail "the coverage and importance images are (nearly) the same ($diff_px pixels differ)"

step "3/5 no EGL: libEGL.so.1 unloadable"
egl="$(readlink -f /usr/lib/x86_64-linux-gnu/libEGL.so.1)"
[[ -f "$egl" ]] || fail "no libEGL.so.1 in the chroot (provision it with libegl1 libegl-mesa0)"
no_egl() {  # no_egl LOG ARGS...: render with libEGL hidden; prints the exit status
    local log="$1"; shift
    set +e
    unshare -m --propagation unchanged sh -c 'mount --bind /dev/null "$0" && exec "$@"' "$egl" \
        timeout 600 blender -b "$out/planned.blend" --command camplace render "$@" >"$log" 2>&1
    echo $?
    set -e
}
rc=$(no_egl "$out/render_no_egl.log" --view coverage --out "$out/cycles_no_egl.png" --resolution "$res" $CAMPLACE_FRAME)
[[ "$rc" == 0 ]] || fail "render without EGL exited with $rc" "$out/render_no_egl.log"
grep -q "(cycles)" "$out/render_no_egl.log" || fail "render without EGL did not use Cycles" "$out/render_no_egl.log"
grep -q "libegl1 libegl-mesa0" "$out/render_no_egl.log" || fail "no note on the missing EGL" "$out/render_no_egl.log"
step "   auto: $(grep 'camplace: note' "$out/render_no_egl.log")"
bc_check_image "$out/cycles_no_egl.png" "$w" "$h"
rc=$(no_egl "$out/render_no_egl_workbench.log" --engine workbench --out "$out/refused.png" --resolution 64x48)
[[ "$rc" == 2 ]] || fail "render --engine workbench without EGL exited with $rc (expected 2)" "$out/render_no_egl_workbench.log"
[[ ! -e "$out/refused.png" ]] || fail "a refused render wrote $out/refused.png"
step "   --engine workbench: $(grep 'camplace: error' "$out/render_no_egl_workbench.log")"

step "4/5 render --animation"
render "$out/render_animation.log" --animation --out "$out/cycle.mp4" --resolution 480x270 \
    || fail "render --animation" "$out/render_animation.log"
step "   $(grep 'written to' "$out/render_animation.log")"
[[ -s "$out/cycle.mp4" || -d "$out/cycle_frames" ]] || fail "no animation written" "$out/render_animation.log"

fi   # CAMPLACE_ONLY_GUI

step "5/5 GUI under Xvfb :$DISPLAY_NUM: Compute Importance, Solid view, the CamPlace tab"
bc_xvfb "$DISPLAY_NUM" 1600x1000 "$out/xvfb.log"
ready="$out/gui_ready.json"
done_flag="$out/screenshot.done"
bc_spawn timeout 500 blender "$out/planned.blend" --window-geometry 0 0 1600 1000 --enable-event-simulate \
    --python /repo/scripts/voxels_gui_view.py -- "$ready" "$done_flag" $CAMPLACE_TOP_SHARE >"$out/gui.log" 2>&1
blender_pid=$BC_PID
for _ in $(seq 4800); do
    [[ -f "$ready" ]] && break
    kill -0 "$blender_pid" 2>/dev/null || break
    sleep 0.1
done
[[ -f "$ready" ]] || fail "the GUI did not get ready" "$out/gui.log"
bc_screenshot "$out/shot.png"
touch "$done_flag"
gui_rc=0
wait "$blender_pid" || gui_rc=$?
[[ $gui_rc -eq 0 ]] || fail "Blender GUI exited with $gui_rc" "$out/gui.log"
step "   $(python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print("objects", d["importance_objects"], "voxel-steps", d["voxel_steps"], "cubes shown", d["cubes_shown"], "at frame", d["frame"], "Compute Importance to display %.1f s" % d["importance_s"])' "$ready")"
python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); sys.exit(not (d["importance_objects"] == ["CamPlace Importance"] and d["cubes_shown"] > 0))' "$ready" \
    || fail "expected one importance object showing cubes" "$out/gui.log"
bc_check_image "$out/shot.png" 1600 1000

if grep -n -E 'Traceback|Aborted|Assertion' "$out"/*.log; then
    step "FAIL: a Blender log has a Traceback or an abort (above)"
    exit 1
fi
step "logs clean"
