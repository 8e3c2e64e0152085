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
# Output: $OUT_DIR (default out/ur3_gui/): logs, ur3.blend, ur3_planned.blend, plan/, gui_ready.json, shot.png; the screenshot
# is copied to docs/images/blender_ur3_plan.png.
#   CAMPLACE_CHROOT   chroot directory (default /var/cache/camplace/trixie)
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
DISPLAY_NUM=97

if [[ "${1:-}" != "--inside" ]]; then
    # ---- on the host ----
    version="$(sed -n 's/^version *= *"\(.*\)"/\1/p' "$REPO/blender_manifest.toml")"
    zip="$(realpath "${1:-$REPO/dist/camplace-$version-linux_x64.zip}")"
    out="${OUT_DIR:-$REPO/out/ur3_gui}"
    [[ -f "$zip" ]] || { echo "ur3_gui_screenshot: no $zip; run make extension" >&2; exit 1; }
    case "$zip" in "$REPO"/*) ;; *) echo "ur3_gui_screenshot: $zip must lie inside $REPO" >&2; exit 1 ;; esac
    [[ -d "$REPO/.venv/lib/python3.11/site-packages/cmeel.prefix/share/example-robot-data" ]] || {
        echo "ur3_gui_screenshot: the project venv .venv (with example-robot-data) is missing" >&2; exit 1; }
    mkdir -p "$out"
    out="$(realpath "$out")"
    case "$out" in "$REPO"/*) ;; *) echo "ur3_gui_screenshot: OUT_DIR must lie inside $REPO" >&2; exit 1 ;; esac
    rm -rf "$out"/*.log "$out"/*.json "$out"/*.blend "$out"/shot.png "$out"/screenshot.done "$out"/plan
    "$REPO/scripts/provision_blender_chroot.sh"
    start=$(date +%s)
    "$REPO/scripts/in_chroot.sh" bash /repo/scripts/ur3_gui_screenshot.sh --inside \
        "/repo/${zip#"$REPO"/}" "/repo/${out#"$REPO"/}"
    mkdir -p "$REPO/docs/images"
    cp "$out/shot.png" "$REPO/docs/images/blender_ur3_plan.png"
    echo "ur3_gui_screenshot: OK in $(( $(date +%s) - start )) s; screenshot docs/images/blender_ur3_plan.png"
    exit 0
fi

# ---- inside the chroot (cwd /repo, HOME and TMPDIR a fresh temporary folder) ----
zip="$2"
out="$3"
work="$out"   # the .blend files stay there for a look afterwards
pids=()
cleanup() {
    local p
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
}
trap cleanup EXIT
step() { printf '[ur3_gui] %s\n' "$*" >&2; }
fail() { [[ -n "${2:-}" && -f "$2" ]] && tail -n 40 "$2" >&2; step "FAIL: $1"; exit 1; }

step "1/4 install $zip ($(blender --version 2>/dev/null | head -n1))"
timeout 300 blender -b --command extension install-file -r user_default -e "$zip" >"$out/install.log" 2>&1 \
    || fail "install" "$out/install.log"
grep -q 'Installed "camplace"' "$out/install.log" || fail "install" "$out/install.log"

step "2/4 import-cell sample_scenes/ur3_cell/cell.toml"
ROS_PACKAGE_PATH=/repo/.venv/lib/python3.11/site-packages/cmeel.prefix/share \
    timeout 300 blender -b --command camplace import-cell /repo/sample_scenes/ur3_cell/cell.toml \
    --save "$work/ur3.blend" >"$out/import.log" 2>&1 || fail "import-cell" "$out/import.log"

step "3/4 plan --max-cameras 3 (about a minute)"
timeout 600 blender -b "$work/ur3.blend" --command camplace plan --max-cameras 3 --out "$out/plan" \
    --save "$work/ur3_planned.blend" >"$out/plan.log" 2>&1 || fail "plan" "$out/plan.log"
[[ -f "$out/plan/plan.json" && -f "$work/ur3_planned.blend" ]] || fail "plan outputs" "$out/plan.log"

step "4/4 GUI under Xvfb :$DISPLAY_NUM, importance + CamPlace tab, screenshot"
rm -f "/tmp/.X11-unix/X$DISPLAY_NUM" "/tmp/.X$DISPLAY_NUM-lock"
Xvfb ":$DISPLAY_NUM" -screen 0 1600x1000x24 -nolisten tcp >"$out/xvfb.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do [[ -S "/tmp/.X11-unix/X$DISPLAY_NUM" ]] && break; sleep 0.1; done
[[ -S "/tmp/.X11-unix/X$DISPLAY_NUM" ]] || fail "Xvfb did not start" "$out/xvfb.log"
export DISPLAY=":$DISPLAY_NUM"
ready="$out/gui_ready.json"
done_flag="$out/screenshot.done"
# --enable-event-simulate: Blender < 5.0 can only switch sidebar tabs by (simulated) input.
timeout 400 blender "$work/ur3_planned.blend" --window-geometry 0 0 1600 1000 --enable-event-simulate \
    --python /repo/scripts/ur3_gui_view.py -- "$ready" "$done_flag" >"$out/gui.log" 2>&1 &
blender_pid=$!
pids+=($blender_pid)
for _ in $(seq 3600); do
    grep -q '^UR3_GUI_READY' "$out/gui.log" 2>/dev/null && [[ -f "$ready" ]] && break
    kill -0 "$blender_pid" 2>/dev/null || break
    sleep 0.1
done
[[ -f "$ready" ]] || fail "the GUI did not get ready" "$out/gui.log"
xwd -root -silent -display "$DISPLAY" | convert xwd:- "$out/shot.png"
touch "$done_flag"
gui_rc=0
wait "$blender_pid" || gui_rc=$?
[[ $gui_rc -eq 0 ]] || fail "Blender GUI exited with $gui_rc" "$out/gui.log"
[[ -s "$out/shot.png" ]] || fail "no screenshot"
step "   $(python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print("frame", d["frame"], "cameras", d["cameras"], "coverage %.2f%%" % (100 * d["coverage"]))' "$ready")"
step "   screenshot $(identify -format '%wx%h' "$out/shot.png" 2>/dev/null) -> $out/shot.png"

if grep -n 'Traceback' "$out"/*.log; then
    step "FAIL: a Blender log has a Traceback (above)"
    exit 1
fi
step "logs clean"
