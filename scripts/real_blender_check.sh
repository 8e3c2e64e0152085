#!/usr/bin/env bash
# Tier 2 of the Blender tests: the built linux zip in a real Blender (Debian trixie's 4.3.2,
# Python 3.13, numpy 2.x) inside the chroot of scripts/provision_blender_chroot.sh.
#
#   scripts/real_blender_check.sh [ZIP]     (default: dist/camplace-<version>-linux_x64.zip)
#
# Steps, all in one chroot session (one temporary HOME):
#   1. blender -b --command extension install-file -r user_default -e ZIP
#   2. blender -b --python-expr ...: the add-on is enabled, its settings registered, and
#      trimesh/embreex/yourdfpy/lxml/collada import from the extension's wheels (embree ray test,
#      a URDF parsed, the bundled core imported); also turns the splash screen off for step 3
#   3. the GUI under `Xvfb :99 -screen 0 1600x1000x24`, with scripts/blender_gui_probe.py opening
#      the 3D View sidebar on the CamPlace tab; `xwd -root -silent | convert xwd:- shot.png`, which
#      must be 1600x1000 and not blank (grey mean and standard deviation > 0.02)
#   4. fails when a Blender log has "Traceback" or "Error"
# Output: $OUT_DIR (default out/real_blender/, inside the repository): logs, check.json,
# gui_ready.json, shot.png. Nothing tracked is written; `make docs-images` copies shot.png to
# docs/images/blender_gui.png.
#   CAMPLACE_CHROOT   chroot directory (default /var/cache/camplace/trixie)
set -euo pipefail

BC_NAME=real_blender
source "$(dirname "${BASH_SOURCE[0]}")/blender_common.sh"
REPO="$CAMPLACE_REPO"

if [[ "${1:-}" != "--inside" ]]; then
    # ---- on the host ----
    bc_host_setup "$REPO/out/real_blender" "${1:-}"
    rm -f "$BC_OUT"/*.log "$BC_OUT"/*.json "$BC_OUT"/shot.png "$BC_OUT"/screenshot.done
    start=$(date +%s)
    bc_in_chroot bash /repo/scripts/real_blender_check.sh --inside "$(bc_in_repo "$BC_ZIP")" "$(bc_in_repo "$BC_OUT")"
    echo "real_blender_check: OK in $(( $(date +%s) - start )) s; screenshot ${BC_OUT#"$REPO"/}/shot.png"
    exit 0
fi

# ---- inside the chroot (cwd /repo, HOME a fresh temporary folder) ----
zip="$2"
out="$3"
DISPLAY_NUM=99
step() { bc_step "$@"; }

step "blender --version: $(blender --version 2>/dev/null | head -n1)"

step "1/3 install $zip"
bc_install "$zip" "$out/install.log"

step "2/3 add-on enabled, bundled wheels import (blender -b --python-expr)"
cat >"$out/probe.urdf" <<'URDF'
<?xml version="1.0"?>
<robot name="probe">
  <link name="base"><collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision></link>
  <link name="arm"><collision><geometry><cylinder radius="0.05" length="0.4"/></geometry></collision></link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/><origin xyz="0 0 0.05"/><axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="1" velocity="1"/>
  </joint>
</robot>
URDF
CHECK_EXPR=$(cat <<'PY'
import json, os, sys
import addon_utils, bpy
module = "bl_ext.user_default.camplace"
assert addon_utils.check(module) == (True, True), addon_utils.check(module)
settings = bpy.context.scene.camplace
assert settings.max_cameras == type(settings).bl_rna.properties["max_cameras"].default
import trimesh, embreex, yourdfpy, lxml.etree, collada, numpy
site = os.path.join(bpy.utils.user_resource("EXTENSIONS"), ".local", "lib",
                    "python{}.{}".format(*sys.version_info[:2]), "site-packages")
files = {m.__name__: m.__file__ for m in (trimesh, embreex, yourdfpy, lxml.etree, collada)}
for name, path in files.items():
    assert path.startswith(site + os.sep), (name, path, site)
mesh = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
assert type(mesh.ray).__module__ == "trimesh.ray.ray_pyembree", type(mesh.ray)
hits = sorted(float(z) for z in mesh.ray.intersects_location([[0, 0, -5.0]], [[0, 0, 1.0]])[0][:, 2])
assert hits == [-0.5, 0.5], hits
urdf = yourdfpy.URDF.load(os.environ.get("CAMPLACE_PROBE_URDF", "out/real_blender/probe.urdf"))
assert sorted(urdf.link_map) == ["arm", "base"], sorted(urdf.link_map)
core = __import__(module + ".core", fromlist=["*"])
bpy.context.preferences.view.show_splash = False
bpy.ops.wm.save_userpref()
result = {"blender": bpy.app.version_string, "python": sys.version.split()[0], "numpy": numpy.__version__,
          "trimesh": trimesh.__version__, "files": files, "core": core.__file__, "hits_z": hits}
with open(os.environ["CAMPLACE_CHECK_JSON"], "w") as fh:
    json.dump(result, fh, indent=2)
print("CHECK OK", json.dumps(result))
PY
)
CAMPLACE_PROBE_URDF="$out/probe.urdf" CAMPLACE_CHECK_JSON="$out/check.json" \
    timeout 300 blender -b --python-exit-code 1 --python-expr "$CHECK_EXPR" >"$out/check.log" 2>&1 || {
    cat "$out/check.log" >&2; step "check failed"; exit 1; }
grep -q '^CHECK OK' "$out/check.log" || { cat "$out/check.log" >&2; exit 1; }
step "   $(python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print("Python", d["python"], "numpy", d["numpy"], "trimesh", d["trimesh"])' "$out/check.json")"

step "3/3 GUI under Xvfb :$DISPLAY_NUM, sidebar on the CamPlace tab, screenshot"
bc_xvfb "$DISPLAY_NUM" 1600x1000 "$out/xvfb.log"
ready="$out/gui_ready.json"
done_flag="$out/screenshot.done"
# --enable-event-simulate: Blender < 5.0 can only switch sidebar tabs by (simulated) input.
bc_spawn timeout 300 blender --window-geometry 0 0 1600 1000 --enable-event-simulate \
    --python /repo/scripts/blender_gui_probe.py -- "$ready" "$done_flag" >"$out/gui.log" 2>&1
blender_pid=$BC_PID
for _ in $(seq 1200); do
    [[ -f "$ready" ]] && break
    kill -0 "$blender_pid" 2>/dev/null || break
    sleep 0.1
done
[[ -f "$ready" ]] || { cat "$out/gui.log" >&2; step "the GUI did not get ready"; exit 1; }
bc_screenshot "$out/shot.png"
touch "$done_flag"
gui_rc=0
wait "$blender_pid" || gui_rc=$?
[[ $gui_rc -eq 0 ]] || { cat "$out/gui.log" >&2; step "Blender GUI exited with $gui_rc"; exit 1; }
python3 - "$ready" <<'PY'
import json, sys
info = json.load(open(sys.argv[1]))
assert info["panel_registered"], info
assert info["view3d"] and all(a["sidebar_shown"] and a["category"] == "CamPlace" for a in info["view3d"]), info
print("[real_blender]    window", info["window_size"], "3D view", info["view3d"][0]["area_size"],
      "sidebar width", info["view3d"][0]["sidebar_width"], file=sys.stderr)
PY
bc_check_image "$out/shot.png" 1600 1000

# Blender prints errors of add-ons, registration and Python to its log, often without failing.
if grep -nE 'Traceback|Error' "$out/install.log" "$out/check.log" "$out/gui.log"; then
    step "Blender logs contain errors (above)"
    exit 1
fi
step "logs clean"
