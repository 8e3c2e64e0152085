# Shared by the real-Blender scripts (scripts/real_blender_check.sh, scripts/ur3_gui_screenshot.sh,
# tests/blender/real_addon_check.sh); sourced, not run:
#
#   BC_NAME=my_script; source "$(dirname "${BASH_SOURCE[0]}")/blender_common.sh"
#
# On the host:
#   bc_host_setup DEFAULT_OUT [ZIP]   sets BC_ZIP (default dist/camplace-<version>-linux_x64.zip) and
#                                     BC_OUT ($OUT_DIR or DEFAULT_OUT), both absolute and inside the
#                                     repository (the chroot sees it at /repo); creates BC_OUT and
#                                     provisions the chroot (cached)
#   bc_in_repo PATH                   PATH as the chroot sees it (/repo/...)
#   bc_in_chroot CMD ARGS...          scripts/in_chroot.sh CMD ARGS...
# Inside the chroot (cwd /repo, a fresh HOME):
#   bc_spawn CMD ARGS...              start CMD in the background; sets BC_PID; killed (and waited
#                                     for) on exit by the EXIT trap this file installs
#   bc_install ZIP LOG                blender -b --command extension install-file -r user_default -e ZIP
#   bc_xvfb NUM WxH LOG               Xvfb :NUM with one screen WxHx24, waits for its socket, exports DISPLAY
#   bc_screenshot PNG                 xwd -root | convert xwd:- PNG (the whole X screen)
#   bc_check_image PNG W H            PNG is W x H pixels, not blank: grey mean and standard deviation
#                                     above 0.02 (ImageMagick); prints them
# Both sides:
#   bc_step MSG, bc_fail MSG [LOG]    progress line / error line (with the last 40 lines of LOG), exit 1
#   bc_version                        the extension version in blender_manifest.toml
# Variables: CAMPLACE_REPO (the repository), BC_NAME (message prefix), CAMPLACE_CHROOT (see in_chroot.sh).

CAMPLACE_REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BC_NAME="${BC_NAME:-$(basename "$0" .sh)}"

bc_step() { printf '[%s] %s\n' "$BC_NAME" "$*" >&2; }

bc_fail() {
    if [[ -n "${2:-}" && -f "$2" ]]; then tail -n 40 "$2" >&2; fi
    bc_step "FAIL: $1"
    exit 1
}

bc_version() { sed -n 's/^version *= *"\(.*\)"/\1/p' "$CAMPLACE_REPO/blender_manifest.toml"; }

_bc_inside_repo() {  # _bc_inside_repo WHAT PATH
    case "$2" in "$CAMPLACE_REPO"/*) ;; *) bc_fail "$1 $2 must lie inside $CAMPLACE_REPO (the chroot sees only that)" ;; esac
}

bc_host_setup() {  # bc_host_setup DEFAULT_OUT [ZIP]
    local default_out="$1" zip="${2:-}"
    [[ -n "$zip" ]] || zip="$CAMPLACE_REPO/dist/camplace-$(bc_version)-linux_x64.zip"
    [[ -f "$zip" ]] || bc_fail "no $zip; run make extension"
    BC_ZIP="$(realpath "$zip")"
    _bc_inside_repo "the zip" "$BC_ZIP"
    mkdir -p "${OUT_DIR:-$default_out}"
    BC_OUT="$(realpath "${OUT_DIR:-$default_out}")"
    _bc_inside_repo "OUT_DIR" "$BC_OUT"
    "$CAMPLACE_REPO/scripts/provision_blender_chroot.sh"
}

bc_in_repo() { printf '/repo/%s' "${1#"$CAMPLACE_REPO"/}"; }

bc_in_chroot() { "$CAMPLACE_REPO/scripts/in_chroot.sh" "$@"; }

BC_PIDS=()
_bc_cleanup() {
    local p
    for p in "${BC_PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
    for p in "${BC_PIDS[@]}"; do wait "$p" 2>/dev/null || true; done
}
trap _bc_cleanup EXIT

bc_spawn() {
    "$@" &
    BC_PID=$!
    BC_PIDS+=("$BC_PID")
}

bc_install() {  # bc_install ZIP LOG
    timeout 300 blender -b --command extension install-file -r user_default -e "$1" >"$2" 2>&1 \
        || bc_fail "install $1" "$2"
    grep -q 'Installed "camplace"' "$2" || bc_fail "install $1: no 'Installed \"camplace\"' in $2" "$2"
}

bc_xvfb() {  # bc_xvfb NUM WxH LOG
    local num="$1" size="$2" log="$3"
    rm -f "/tmp/.X11-unix/X$num" "/tmp/.X$num-lock"
    bc_spawn Xvfb ":$num" -screen 0 "${size}x24" -nolisten tcp >"$log" 2>&1
    for _ in $(seq 100); do [[ -S "/tmp/.X11-unix/X$num" ]] && break; sleep 0.1; done
    [[ -S "/tmp/.X11-unix/X$num" ]] || bc_fail "Xvfb :$num did not start" "$log"
    export DISPLAY=":$num"
}

bc_screenshot() { xwd -root -silent -display "$DISPLAY" | convert xwd:- "$1"; }

bc_check_image() {  # bc_check_image PNG W H
    local png="$1" w="$2" h="$3" stats
    [[ -s "$png" ]] || bc_fail "no screenshot $png"
    stats="$(convert "$png" -colorspace Gray -format '%w %h %[fx:mean] %[fx:standard_deviation]' info:)" \
        || bc_fail "ImageMagick cannot read $png"
    read -r iw ih mean sd <<<"$stats"
    [[ "$iw" == "$w" && "$ih" == "$h" ]] || bc_fail "$png is ${iw}x${ih}, expected ${w}x${h}"
    awk -v m="$mean" -v s="$sd" 'BEGIN { exit !(m > 0.02 && s > 0.02) }' \
        || bc_fail "$png looks blank: grey mean $mean, standard deviation $sd (both must exceed 0.02)"
    bc_step "   screenshot ${iw}x${ih}, grey mean $mean, standard deviation $sd -> $png"
}
