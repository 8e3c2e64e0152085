#!/usr/bin/env bash
# Run a command inside the Blender chroot made by scripts/provision_blender_chroot.sh.
#
#   scripts/in_chroot.sh COMMAND [ARGS...]
#   scripts/in_chroot.sh blender --version
#
# Inside: /proc is mounted, /dev bind-mounted (recursively: /dev/shm, /dev/pts), this repository
# bind-mounted at /repo (the working directory), HOME a fresh temporary folder (removed
# afterwards; TMPDIR inside it), a clean environment (PATH, HOME, TMPDIR, LANG, TERM, plus DISPLAY
# and CAMPLACE_* if set).
# Where `unshare` works the mounts live in a private mount namespace, so they vanish with the
# command even if it is killed and concurrent runs do not interfere; the EXIT trap unmounts
# them in every case.  Exit status: the command's.
#   CAMPLACE_CHROOT  chroot directory (default /var/cache/camplace/trixie)
set -euo pipefail

CHROOT="${CAMPLACE_CHROOT:-/var/cache/camplace/trixie}"
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

if [[ $# -eq 0 ]]; then
    echo "usage: $0 COMMAND [ARGS...]" >&2; exit 2
fi
if [[ $EUID -ne 0 ]]; then
    echo "in_chroot.sh: must run as root (mount, chroot)" >&2; exit 1
fi
if [[ ! -f "$CHROOT/.camplace-provisioned" ]]; then
    echo "in_chroot.sh: $CHROOT is not provisioned; run scripts/provision_blender_chroot.sh" >&2; exit 1
fi

# Re-run in a private mount namespace when possible.
if [[ -z "${_CAMPLACE_IN_NS:-}" ]] && unshare --mount --propagation private true 2>/dev/null; then
    _CAMPLACE_IN_NS=1 exec unshare --mount --propagation private "$0" "$@"
fi

mounted=()
home_dir=""
cleanup() {
    local i
    for (( i=${#mounted[@]}-1; i>=0; i-- )); do
        umount -R "${mounted[$i]}" 2>/dev/null || umount -l "${mounted[$i]}" 2>/dev/null || true
    done
    if [[ -n "$home_dir" ]]; then rm -rf --one-file-system "$home_dir"; fi
}
trap cleanup EXIT

mount_once() {  # mount_once TARGET MOUNT-ARGS...
    local target="$1"; shift
    mkdir -p "$target"
    if ! mountpoint -q "$target"; then
        mount "$@" "$target"
        mounted+=("$target")
    fi
}
mount_once "$CHROOT/proc" -t proc proc
mount_once "$CHROOT/dev" --rbind /dev
if [[ -z "${_CAMPLACE_IN_NS:-}" ]]; then
    mount --make-rslave "$CHROOT/dev"   # never propagate unmounts back to the host's /dev
fi
mount_once "$CHROOT/repo" --bind "$REPO"

home_dir="$(mktemp -d "$CHROOT/tmp/camplace-home.XXXXXX")"
chmod 700 "$home_dir"
inner_home="/tmp/$(basename "$home_dir")"

mkdir -m 700 "$home_dir/tmp"
envs=(PATH=/usr/local/bin:/usr/bin:/bin:/usr/sbin:/sbin HOME="$inner_home" TMPDIR="$inner_home/tmp"
      LANG=C.UTF-8 TERM="${TERM:-dumb}")
[[ -n "${DISPLAY:-}" ]] && envs+=(DISPLAY="$DISPLAY")
while IFS='=' read -r name value; do
    envs+=("$name=$value")
done < <(env | grep -E '^CAMPLACE_[A-Z0-9_]*=' || true)

set +e
chroot "$CHROOT" /usr/bin/env -i "${envs[@]}" /bin/sh -c 'cd /repo && exec "$@"' sh "$@"
rc=$?
set -e
exit $rc
