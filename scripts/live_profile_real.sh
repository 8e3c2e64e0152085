#!/usr/bin/env bash
# scripts/live_profile.py in the real Blender 4.3 of the chroot (root): the re-plan's stages and
# the live updates' times on a cell (default the UR3 sample), printed.
#
#   scripts/live_profile_real.sh [CELL] [ZIP]
set -euo pipefail

BC_NAME=live_profile
source "$(dirname "${BASH_SOURCE[0]}")/blender_common.sh"
REPO="$CAMPLACE_REPO"

if [[ "${1:-}" != "--inside" ]]; then
    cell="${1:-sample_scenes/ur3_cell/cell.toml}"
    bc_host_setup "$REPO/out/live_profile" "${2:-}"
    bc_in_chroot bash /repo/scripts/live_profile_real.sh --inside "$(bc_in_repo "$BC_ZIP")" "$(bc_in_repo "$BC_OUT")" "/repo/$cell"
    exit 0
fi
bc_install "$2" "$3/install.log"
ROS_PACKAGE_PATH=/repo/.venv/lib/python3.11/site-packages/cmeel.prefix/share \
    timeout 900 blender -b --python /repo/scripts/live_profile.py -- "$4" 2>&1 | grep -v '^$'
