#!/usr/bin/env bash
# The add-on's batch commands and modal operator in a real Blender (the chroot of
# scripts/provision_blender_chroot.sh, Blender 4.3.2), with the built linux zip, compared with
# the core CLI on the same cell (tests/data/arm2_cell.toml):
#
#   tests/blender/real_addon_check.sh [ZIP]   (needs root and .venv; default dist/camplace-<version>-linux_x64.zip)
#
#   on the host:  .venv/bin/camplace plan CELL --max-cameras 3 --no-cache --out OUT/core_plan
#   in the chroot (one session, one temporary HOME):
#     blender -b --command extension install-file -r user_default -e ZIP
#     blender -b --command camplace import-cell CELL --save OUT/arm2.blend
#     blender -b OUT/arm2.blend --command camplace plan --max-cameras 3 --out OUT/plan --save OUT/planned.blend
#     blender -b OUT/planned.blend --command camplace evaluate --cameras OUT/plan/plan.json --out OUT/eval
#     the same with the plan's first 2 cameras only (OUT/first2.json) --out OUT/eval_first2
#     plan on a missing .blend: exit 2, nothing written
#     the GUI (Xvfb :98) on OUT/arm2.blend running CAMPLACE_OT_plan modally (tests/blender/real_modal_probe.py)
#   on the host:  tests/blender/compare_plans.py OUT/core_plan/plan.json OUT/plan/plan.json \
#                     --evaluation OUT/eval/evaluation.json --evaluation OUT/eval_first2/evaluation.json
#                 (same cameras: positions within 1e-6 m, forward within 1e-3, each camera's cumulative
#                 coverage and the plan's within 1e-6; each evaluation's coverage is the plan's after as
#                 many cameras: with 3 cameras the arm2 cell is fully covered, the first 2 cover 99.7 %),
#                 and the modal plan's coverage is the batch plan's
# Fails on any Traceback in a Blender log. Output: $OUT_DIR (default out/addon_real_check/).
#   CAMPLACE_CHROOT   chroot directory (default /var/cache/camplace/trixie)
set -euo pipefail

BC_NAME=real_addon_check
source "$(dirname "${BASH_SOURCE[0]}")/../../scripts/blender_common.sh"
REPO="$CAMPLACE_REPO"
CELL=tests/data/arm2_cell.toml
CAMERAS=3

if [[ "${1:-}" != "--inside" ]]; then
    # ---- on the host ----
    PY="$REPO/.venv/bin/python"
    [[ -x "$REPO/.venv/bin/camplace" ]] || bc_fail "the project venv .venv is missing; run make venv"
    bc_host_setup "$REPO/out/addon_real_check" "${1:-}"
    o="$BC_OUT"
    rm -rf "${o:?}"/*
    start=$(date +%s)
    bc_step "core CLI: camplace plan $CELL --max-cameras $CAMERAS"
    "$REPO/.venv/bin/camplace" plan "$REPO/$CELL" --max-cameras "$CAMERAS" --no-cache --quiet \
        --out "$o/core_plan" >"$o/core_plan.log" 2>&1 || bc_fail "core CLI plan" "$o/core_plan.log"
    bc_in_chroot bash /repo/tests/blender/real_addon_check.sh --inside "$(bc_in_repo "$BC_ZIP")" "$(bc_in_repo "$o")"
    bc_step "compare the Blender plan and evaluation with the core CLI's plan"
    "$PY" "$REPO/tests/blender/compare_plans.py" "$o/core_plan/plan.json" "$o/plan/plan.json" \
        --evaluation "$o/eval/evaluation.json" --evaluation "$o/eval_first2/evaluation.json" || bc_fail "the real Blender's plan differs from the core CLI's (above)"
    "$PY" - "$o/plan/plan.json" "$o/modal.json" <<'PY' || bc_fail "the modal plan's coverage differs from the batch plan's"
import json, sys
plan, modal = (json.load(open(p)) for p in sys.argv[1:])
print(f"real_addon_check: modal plan: cameras {modal['cameras']}, coverage {modal['coverage']} (batch plan {plan['coverage']})")
assert len(modal["cameras"]) == len(plan["cameras"]), (modal["cameras"], len(plan["cameras"]))
assert abs(modal["coverage"] - plan["coverage"]) <= 1e-6, (modal["coverage"], plan["coverage"])
PY
    echo "real_addon_check: OK in $(( $(date +%s) - start )) s ($(sed -n 's/^blender=//p' "${CAMPLACE_CHROOT:-/var/cache/camplace/trixie}/.camplace-provisioned"))"
    exit 0
fi

# ---- inside the chroot (cwd /repo, HOME a fresh temporary folder) ----
zip="$2"
o="$3"
fail() { bc_fail "$@"; }
bc_step "1/7 install $zip ($(blender --version 2>/dev/null | head -n1))"
bc_install "$zip" "$o/install.log"
bc_step "2/7 import-cell $CELL"
timeout 300 blender -b --command camplace import-cell "/repo/$CELL" --save "$o/arm2.blend" >"$o/import.log" 2>&1 \
    || fail "import-cell" "$o/import.log"
bc_step "3/7 plan --max-cameras $CAMERAS"
timeout 300 blender -b "$o/arm2.blend" --command camplace plan --max-cameras "$CAMERAS" --out "$o/plan" \
    --save "$o/planned.blend" >"$o/plan.log" 2>&1 || fail "plan" "$o/plan.log"
[[ -f "$o/plan/plan.json" && -f "$o/plan/importance.npz" && -f "$o/planned.blend" ]] || fail "plan outputs" "$o/plan.log"
bc_step "4/7 evaluate --cameras plan/plan.json"
timeout 300 blender -b "$o/planned.blend" --command camplace evaluate --cameras "$o/plan/plan.json" --out "$o/eval" \
    >"$o/eval.log" 2>&1 || fail "evaluate" "$o/eval.log"
[[ -f "$o/eval/evaluation.json" ]] || fail "evaluate wrote no $o/eval/evaluation.json" "$o/eval.log"
bc_step "5/7 evaluate --cameras first2.json (the plan's first 2 cameras)"
python3 - "$o/plan/plan.json" "$o/first2.json" <<'PY' || fail "first2.json"
import json, sys
cams = json.load(open(sys.argv[1]))["cameras"][:2]
json.dump([{k: c[k] for k in ("name", "position", "forward", "up")} for c in cams], open(sys.argv[2], "w"), indent=1)
PY
timeout 300 blender -b "$o/planned.blend" --command camplace evaluate --cameras "$o/first2.json" --out "$o/eval_first2" \
    >"$o/eval_first2.log" 2>&1 || fail "evaluate first2.json" "$o/eval_first2.log"
bc_step "6/7 plan on a missing .blend"
rc=0; timeout 300 blender -b "$o/missing.blend" --command camplace plan --out "$o/nope" >"$o/missing.log" 2>&1 || rc=$?
[[ $rc -eq 2 && ! -e "$o/nope" ]] && grep -q "no .blend file is loaded" "$o/missing.log" \
    || fail "plan on a missing .blend gave rc=$rc (expected 2, nothing written, 'no .blend file is loaded')" "$o/missing.log"
bc_step "7/7 GUI under Xvfb :98, CAMPLACE_OT_plan modal"
bc_xvfb 98 1280x800 "$o/xvfb.log"
timeout 200 blender "$o/arm2.blend" --python /repo/tests/blender/real_modal_probe.py -- "$o/modal.json" \
    >"$o/gui.log" 2>&1 || fail "GUI run" "$o/gui.log"
python3 - "$o/modal.json" <<'PY' || fail "modal plan" "$o/gui.log"
import json, sys
d = json.load(open(sys.argv[1]))
assert d["started"] == ["RUNNING_MODAL"] and d["after_invoke"] == "" and d["result_kind"] == "plan" and d["cameras"], d
PY
if grep -l "Traceback" "$o"/*.log; then fail "a Blender log has a Traceback (files above)"; fi
bc_step "chroot steps OK"
