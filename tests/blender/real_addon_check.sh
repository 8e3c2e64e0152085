#!/usr/bin/env bash
# The add-on's batch commands and modal operator in a real Blender (the chroot of
# scripts/provision_blender_chroot.sh, Blender 4.3.2), with the built linux zip:
#   import-cell → .blend, plan --out --save, evaluate, plan on a missing .blend (exit 2),
#   and the GUI (Xvfb) running CAMPLACE_OT_plan modally.
#   tests/blender/real_addon_check.sh        (needs root, dist/camplace-<version>-linux_x64.zip)
# Output in out/addon_real_check/.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
if [[ "${1:-}" != "--inside" ]]; then
    version="$(sed -n 's/^version *= *"\(.*\)"/\1/p' "$REPO/blender_manifest.toml")"
    [[ -f "$REPO/dist/camplace-$version-linux_x64.zip" ]] || { echo "no dist zip; make -f mk/blender.mk extension" >&2; exit 1; }
    mkdir -p "$REPO/out/addon_real_check"
    exec "$REPO/scripts/in_chroot.sh" bash /repo/tests/blender/real_addon_check.sh --inside "$version"
fi
o=/repo/out/addon_real_check
rm -rf "$o"/*
fail() { echo "real_addon_check: FAIL: $*" >&2; exit 1; }
blender -b --command extension install-file -r user_default -e "/repo/dist/camplace-$2-linux_x64.zip" >"$o/install.log" 2>&1 \
    || fail "install (see $o/install.log)"
blender -b --command camplace import-cell /repo/tests/data/arm2_cell.toml --save "$o/arm2.blend" >"$o/import.log" 2>&1 \
    || fail "import-cell"
blender -b "$o/arm2.blend" --command camplace plan --max-cameras 3 --out "$o/plan" --save "$o/planned.blend" \
    >"$o/plan.log" 2>&1 || fail "plan"
[[ -f "$o/plan/plan.json" && -f "$o/plan/importance.npz" && -f "$o/planned.blend" ]] || fail "plan outputs"
blender -b "$o/planned.blend" --command camplace evaluate --cameras "$o/plan/plan.json" --out "$o/eval" \
    >"$o/eval.log" 2>&1 || fail "evaluate"
rc=0; blender -b "$o/missing.blend" --command camplace plan --out "$o/nope" >"$o/missing.log" 2>&1 || rc=$?
[[ $rc -eq 2 && ! -e "$o/nope" ]] && grep -q "no .blend file is loaded" "$o/missing.log" || fail "missing .blend gave rc=$rc"
rm -f /tmp/.X11-unix/X98 /tmp/.X98-lock
Xvfb :98 -screen 0 1280x800x24 -nolisten tcp >"$o/xvfb.log" 2>&1 &
xvfb=$!
trap 'kill $xvfb 2>/dev/null || true' EXIT
for _ in $(seq 100); do [[ -S /tmp/.X11-unix/X98 ]] && break; sleep 0.1; done
DISPLAY=:98 timeout 200 blender "$o/arm2.blend" --python /repo/tests/blender/real_modal_probe.py -- "$o/modal.json" \
    >"$o/gui.log" 2>&1 || fail "GUI run"
python3 - "$o/modal.json" <<'PY' || fail "modal plan"
import json, sys
d = json.load(open(sys.argv[1]))
assert d["started"] == ["RUNNING_MODAL"] and d["after_invoke"] == "" and d["result_kind"] == "plan" and d["cameras"], d
print("real_addon_check: modal plan OK:", d["cameras"], "coverage", d["coverage"])
PY
! grep -l "Traceback" "$o"/*.log || fail "a log has a Traceback"
echo "real_addon_check: OK ($(blender --version | head -n1))"
