#!/usr/bin/env python3
"""Fetch the Python wheels that the CamPlace Blender extension bundles.

Blender ships numpy (1.26.4 in Blender 4.2-5.0, 2.x in Debian's 4.3 and Blender 5.1+) but none of
the other libraries ``core/`` needs, so they travel inside the extension zip as wheels listed in
``blender_manifest.toml``.  This script:

1. downloads, for every Blender platform in ``PLATFORMS`` and every Python in ``PYTHON_VERSIONS``,
   the pinned distributions in ``PINS`` with
   ``pip download --only-binary=:all: --no-deps --platform TAG --python-version X.Y``;
2. checks that the downloaded set is closed under each wheel's ``Requires-Dist`` (evaluated for the
   target platform/Python), apart from numpy (provided by Blender) and the extras in
   ``EXTRAS_NOT_FOLLOWED``;
3. keeps exactly one wheel per distribution for each (platform, Python) pair as Blender's builder
   will split them (``--split-platforms``), so pure-Python wheels appear once for all platforms;
4. checks every file against ``scripts/wheels.lock.json`` (name, size, sha256), removes stale
   wheels from ``wheels/`` and rewrites the ``wheels = [...]`` list of ``blender_manifest.toml``.

Usage::

    python3 scripts/fetch_wheels.py            # fetch what is missing, verify, update manifest
    python3 scripts/fetch_wheels.py --check    # offline: wheels/ + manifest match the lock?
    python3 scripts/fetch_wheels.py --relock   # after changing PINS: re-resolve, rewrite the lock
    python3 scripts/fetch_wheels.py --list linux-x64 3.11   # wheel paths for one target
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from email.parser import Parser
from pathlib import Path

try:
    from packaging.markers import Marker
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name, parse_wheel_filename
    from packaging.version import Version
except ImportError:  # pragma: no cover - pip always vendors packaging
    from pip._vendor.packaging.markers import Marker  # type: ignore[no-redef]
    from pip._vendor.packaging.requirements import Requirement  # type: ignore[no-redef]
    from pip._vendor.packaging.utils import canonicalize_name, parse_wheel_filename  # type: ignore[no-redef]
    from pip._vendor.packaging.version import Version  # type: ignore[no-redef]

REPO = Path(__file__).resolve().parent.parent
WHEEL_DIR = REPO / "wheels"
MANIFEST = REPO / "blender_manifest.toml"
LOCK = REPO / "scripts" / "wheels.lock.json"

# Python of the Blender releases we support: 3.11 = Blender 4.2-5.0, 3.13 = Blender 5.1+ and
# Debian trixie's Blender 4.3 (built against the system Python).
PYTHON_VERSIONS = ("3.11", "3.13")

# Blender platform -> pip --platform tag.  pip also accepts every older compatible tag
# (manylinux_2_28 => manylinux_2_17/manylinux2014; macosx_13_0 => 12.x, 11.x, 10.x, universal2).
# glibc 2.28 is what official Blender Linux builds require.  macOS 13 is forced by embreex: its
# 4.4 wheels (4.4.0 and 4.4.0.post1) are tagged macosx_13_0 for both arm64 and x86_64.
PLATFORMS = {
    "linux-x64": "manylinux_2_28_x86_64",
    "windows-x64": "win_amd64",
    "macos-arm64": "macosx_13_0_arm64",
    "macos-x64": "macosx_13_0_x86_64",
}

# Exact pins, inside the ranges of pyproject.toml (trimesh>=4.4,<5; lxml>=5,<7; ...) and equal
# to what the core's development venv resolves.  trimesh/embreex/yourdfpy/lxml/six are what core/
# imports (directly or through yourdfpy); pycollada (+ python-dateutil, + tzdata) lets trimesh load the COLLADA (.dae) visual
# meshes that URDF files reference (e.g. the UR robots of example-robot-data); highspy is
# what the exact optimizer needs.
PINS = {
    "trimesh": "4.12.2",
    "embreex": "4.4.0.post1",
    "yourdfpy": "0.0.60",
    "lxml": "6.2.1",
    "six": "1.17.0",
    "pycollada": "0.9.3",
    "python-dateutil": "4.0.0",
    "tzdata": "2026.6",
    "highspy": "1.16.0",
}
# (distribution, Blender platform) -> version, where a platform needs another pin than PINS.
# pyproject.toml pins embreex 4.4.0 on macOS; 4.4.0.post1 has macOS wheels too (same macOS 13 tag).
PIN_OVERRIDES: dict[tuple[str, str], str] = {
    ("embreex", "macos-arm64"): "4.4.0",
    ("embreex", "macos-x64"): "4.4.0",
}

# Provided by Blender itself; the versions are those that Blender builds ship.
PROVIDED_BY_BLENDER = {"numpy": ("1.26.4", "2.2.4")}

# Requirements with extras that we deliberately do not follow.  yourdfpy declares
# "trimesh[easy]" (scipy, shapely, networkx, rtree, ... ~100 MB); none of it is imported by
# yourdfpy or by core/.  The base requirement (trimesh itself) is still checked.
EXTRAS_NOT_FOLLOWED = {("yourdfpy", "trimesh", "easy")}

# Environment markers for each Blender platform.
MARKER_ENV = {
    "linux-x64": {"sys_platform": "linux", "platform_system": "Linux", "platform_machine": "x86_64", "os_name": "posix"},
    "windows-x64": {"sys_platform": "win32", "platform_system": "Windows", "platform_machine": "AMD64", "os_name": "nt"},
    "macos-arm64": {"sys_platform": "darwin", "platform_system": "Darwin", "platform_machine": "arm64", "os_name": "posix"},
    "macos-x64": {"sys_platform": "darwin", "platform_system": "Darwin", "platform_machine": "x86_64", "os_name": "posix"},
}


def log(msg: str) -> None:
    print(f"[fetch_wheels] {msg}", file=sys.stderr)


def pin_for(dist: str, platform: str) -> str:
    return PIN_OVERRIDES.get((dist, platform), PINS[dist])


def wheel_blender_platforms(filename: str) -> set[str]:
    """Blender platforms a wheel counts for, mirroring blender_ext.py's --split-platforms logic."""
    _, _, _, tags = parse_wheel_filename(filename)
    out: set[str] = set()
    for tag in tags:
        plat = tag.platform
        if plat == "any":
            return set(PLATFORMS)
        if plat.startswith(("manylinux", "musllinux", "linux")) and plat.endswith("_x86_64"):
            out.add("linux-x64")
        elif plat == "win_amd64":
            out.add("windows-x64")
        elif plat.startswith("macosx_"):
            if plat.endswith("_universal2"):
                out |= {"macos-arm64", "macos-x64"}
            elif plat.endswith("_arm64"):
                out.add("macos-arm64")
            elif plat.endswith("_x86_64"):
                out.add("macos-x64")
    return out


def wheel_pythons(filename: str) -> set[str]:
    """Python versions (of PYTHON_VERSIONS) a wheel installs on."""
    _, _, _, tags = parse_wheel_filename(filename)
    out: set[str] = set()
    for tag in tags:
        for py in PYTHON_VERSIONS:
            nodot = py.replace(".", "")
            if tag.interpreter in (f"cp{nodot}", "py3", f"py{nodot}") and tag.abi in (f"cp{nodot}", "none", "abi3"):
                out.add(py)
            elif tag.abi == "abi3" and tag.interpreter.startswith("cp3") and int(tag.interpreter[3:]) <= int(nodot[1:]):
                out.add(py)
    return out


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def pip_download(platform: str, python: str, dest: Path) -> list[str]:
    reqs = [f"{dist}=={pin_for(dist, platform)}" for dist in PINS]
    cmd = [
        sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
        "--only-binary=:all:", "--no-deps", "--implementation", "cp",
        "--platform", PLATFORMS[platform], "--python-version", python,
        "--dest", str(dest), *reqs,
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        errors = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "is ignored: it is neither" not in ln]
        raise SystemExit(f"pip download failed for {platform} / Python {python}:\n" + "\n".join(errors))
    return sorted(p.name for p in dest.glob("*.whl"))


def wheel_requirements(path: Path) -> list[Requirement]:
    with zipfile.ZipFile(path) as zf:
        name = next(n for n in zf.namelist() if n.endswith(".dist-info/METADATA") and n.count("/") == 1)
        meta = Parser().parsestr(zf.read(name).decode("utf-8"))
    return [Requirement(r) for r in meta.get_all("Requires-Dist") or []]


def check_closure(selection: dict[tuple[str, str], dict[str, str]], files: dict[str, Path]) -> list[str]:
    """Every hard requirement of every selected wheel is selected too (or provided by Blender)."""
    problems = []
    for (platform, python), by_dist in sorted(selection.items()):
        env = dict(MARKER_ENV[platform], python_version=python, python_full_version=python + ".0",
                   implementation_name="cpython", platform_python_implementation="CPython", extra="")
        for dist, filename in sorted(by_dist.items()):
            for req in wheel_requirements(files[filename]):
                if req.marker is not None and not req.marker.evaluate(env):
                    continue
                name = canonicalize_name(req.name)
                for extra in sorted(req.extras):
                    if (dist, name, extra) not in EXTRAS_NOT_FOLLOWED:
                        problems.append(f"{platform}/py{python}: {filename} needs {req} (extra '{extra}' not handled)")
                if name in PROVIDED_BY_BLENDER:
                    bad = [v for v in PROVIDED_BY_BLENDER[name] if not req.specifier.contains(v, prereleases=True)]
                    if bad:
                        problems.append(f"{platform}/py{python}: {filename} needs {req}, Blender has {', '.join(bad)}")
                elif name not in by_dist:
                    problems.append(f"{platform}/py{python}: {filename} needs {req}, which is not bundled")
                else:
                    have = parse_wheel_filename(by_dist[name])[1]
                    if not req.specifier.contains(have, prereleases=True):
                        problems.append(f"{platform}/py{python}: {filename} needs {req}, bundled {name} {have}")
    return problems


def resolve(tmp: Path) -> tuple[dict[str, Path], dict[tuple[str, str], dict[str, str]]]:
    """Download every target; return {filename: path} and {(platform, python): {dist: filename}}."""
    files: dict[str, Path] = {}
    for platform in PLATFORMS:
        for python in PYTHON_VERSIONS:
            dest = tmp / f"{platform}-{python}"
            dest.mkdir()
            log(f"pip download for {platform} / Python {python}")
            for name in pip_download(platform, python, dest):
                files.setdefault(name, dest / name)

    # Candidates per target, then one wheel per (target, dist), preferring a wheel that covers
    # more platforms (a macOS universal2 wheel over a single-arch one), so that the zip the
    # builder splits for a platform never holds two wheels of one distribution for one Python.
    candidates: dict[tuple[str, str, str], list[str]] = {}
    for name in files:
        dist = canonicalize_name(parse_wheel_filename(name)[0])
        for platform in wheel_blender_platforms(name):
            for python in wheel_pythons(name):
                candidates.setdefault((platform, python, dist), []).append(name)
    chosen: set[str] = set()
    selection: dict[tuple[str, str], dict[str, str]] = {}
    for platform in PLATFORMS:
        for python in PYTHON_VERSIONS:
            for dist in map(canonicalize_name, PINS):
                names = candidates.get((platform, python, dist))
                if not names:
                    raise SystemExit(f"no wheel of {dist} for {platform} / Python {python}")
                best = max(names, key=lambda n: (len(wheel_blender_platforms(n)), n))
                selection.setdefault((platform, python), {})[dist] = best
                chosen.add(best)
    # With the unchosen wheels dropped, a chosen one must not shadow another for any target.
    for platform in PLATFORMS:
        for python in PYTHON_VERSIONS:
            for dist in map(canonicalize_name, PINS):
                hits = [n for n in chosen if canonicalize_name(parse_wheel_filename(n)[0]) == dist
                        and platform in wheel_blender_platforms(n) and python in wheel_pythons(n)]
                if hits != [selection[(platform, python)][dist]]:
                    raise SystemExit(f"ambiguous wheels for {dist} on {platform} / Python {python}: {hits}")
    return {n: files[n] for n in sorted(chosen)}, selection


def lock_from(files: dict[str, Path], selection: dict[tuple[str, str], dict[str, str]]) -> dict:
    targets: dict[str, list[str]] = {n: [] for n in files}
    for (platform, python), by_dist in sorted(selection.items()):
        for name in by_dist.values():
            targets[name].append(f"{platform}/{python}")
    return {
        "comment": "Generated by scripts/fetch_wheels.py --relock; do not edit by hand.",
        "pins": dict(sorted(PINS.items())),
        "pin_overrides": {f"{d}@{p}": v for (d, p), v in sorted(PIN_OVERRIDES.items())},
        "platforms": PLATFORMS,
        "python_versions": list(PYTHON_VERSIONS),
        "wheels": {
            n: {"sha256": sha256(p), "size": p.stat().st_size, "targets": sorted(targets[n])}
            for n, p in sorted(files.items())
        },
    }


def lock_matches_config(lock: dict) -> bool:
    return (lock.get("pins") == dict(sorted(PINS.items()))
            and lock.get("pin_overrides") == {f"{d}@{p}": v for (d, p), v in sorted(PIN_OVERRIDES.items())}
            and lock.get("platforms") == PLATFORMS
            and lock.get("python_versions") == list(PYTHON_VERSIONS))


def load_lock() -> dict | None:
    if not LOCK.exists():
        return None
    return json.loads(LOCK.read_text())


def write_lock(lock: dict) -> None:
    LOCK.write_text(json.dumps(lock, indent=2, sort_keys=False) + "\n")


MANIFEST_WHEELS_RE = re.compile(r"^wheels\s*=\s*\[[^\]]*\]", re.MULTILINE)


def manifest_wheels_block(names: list[str]) -> str:
    return "wheels = [\n" + "".join(f'  "./wheels/{n}",\n' for n in sorted(names)) + "]"


def update_manifest(names: list[str]) -> bool:
    text = MANIFEST.read_text()
    block = manifest_wheels_block(names)
    if not MANIFEST_WHEELS_RE.search(text):
        raise SystemExit(f"{MANIFEST} has no 'wheels = [...]' list to rewrite")
    new = MANIFEST_WHEELS_RE.sub(lambda _m: block, text, count=1)
    if new != text:
        MANIFEST.write_text(new)
        return True
    return False


def verify_dir(lock: dict) -> list[str]:
    """Problems with wheels/ relative to the lock (missing, wrong hash, extra files)."""
    problems = []
    want = lock["wheels"]
    for name, info in want.items():
        path = WHEEL_DIR / name
        if not path.exists():
            problems.append(f"missing {path.relative_to(REPO)}")
        elif path.stat().st_size != info["size"] or sha256(path) != info["sha256"]:
            problems.append(f"hash mismatch {path.relative_to(REPO)}")
    if WHEEL_DIR.is_dir():
        for path in sorted(WHEEL_DIR.iterdir()):
            if path.name not in want:
                problems.append(f"stale {path.relative_to(REPO)}")
    return problems


def manifest_problems(lock: dict) -> list[str]:
    import tomllib
    listed = tomllib.loads(MANIFEST.read_text()).get("wheels", [])
    want = [f"./wheels/{n}" for n in sorted(lock["wheels"])]
    return [] if listed == want else [f"{MANIFEST.name}: wheels list differs from the lock (run fetch_wheels.py)"]


def cmd_check() -> int:
    lock = load_lock()
    if lock is None:
        log(f"no lock file {LOCK.relative_to(REPO)}; run with --relock")
        return 1
    problems = ([] if lock_matches_config(lock) else ["lock file is out of date with PINS (run --relock)"])
    problems += verify_dir(lock) + manifest_problems(lock)
    for p in problems:
        log(p)
    if not problems:
        log(f"ok: {len(lock['wheels'])} wheels match {LOCK.relative_to(REPO)} and {MANIFEST.name}")
    return 1 if problems else 0


def cmd_list(platform: str, python: str) -> int:
    lock = load_lock()
    if lock is None:
        raise SystemExit("no lock file; run fetch_wheels.py first")
    for name, info in lock["wheels"].items():
        if f"{platform}/{python}" in info["targets"]:
            print(WHEEL_DIR / name)
    return 0


def cmd_fetch(relock: bool) -> int:
    lock = load_lock()
    if lock is not None and not relock:
        if not lock_matches_config(lock):
            raise SystemExit("PINS/PLATFORMS changed since the lock was written: run with --relock")
        if WHEEL_DIR.is_dir():
            for path in sorted(WHEEL_DIR.iterdir()):
                if path.name not in lock["wheels"]:
                    log(f"removing stale {path.name}")
                    path.unlink()
        if not verify_dir(lock):
            changed = update_manifest(list(lock["wheels"]))
            log(f"up to date: {len(lock['wheels'])} wheels in wheels/" + ("; manifest rewritten" if changed else ""))
            return 0
    elif lock is None and not relock:
        raise SystemExit(f"no {LOCK.relative_to(REPO)}: run with --relock to create it")

    with tempfile.TemporaryDirectory(prefix="camplace-wheels-") as tmp_str:
        files, selection = resolve(Path(tmp_str))
        problems = check_closure(selection, files)
        if problems:
            raise SystemExit("dependency check failed:\n  " + "\n  ".join(problems))
        new_lock = lock_from(files, selection)
        if relock:
            write_lock(new_lock)
            log(f"wrote {LOCK.relative_to(REPO)}")
        else:
            assert lock is not None
            if new_lock["wheels"] != lock["wheels"]:
                diff = sorted(set(new_lock["wheels"]) ^ set(lock["wheels"]))
                raise SystemExit("downloaded wheels differ from the lock " + (str(diff) if diff else "(hashes)")
                                 + "; inspect, then run with --relock")
        WHEEL_DIR.mkdir(exist_ok=True)
        for path in WHEEL_DIR.iterdir():
            if path.name not in files:
                log(f"removing stale {path.name}")
                path.unlink()
        for name, src in files.items():
            shutil.copyfile(src, WHEEL_DIR / name)
    final = load_lock() if relock else lock
    assert final is not None
    bad = verify_dir(final)
    if bad:
        raise SystemExit("wheels/ does not match the lock after fetching: " + "; ".join(bad))
    update_manifest(list(final["wheels"]))
    total = sum(i["size"] for i in final["wheels"].values())
    log(f"{len(final['wheels'])} wheels ({total / 1e6:.1f} MB) in wheels/; {MANIFEST.name} updated")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--check", action="store_true", help="verify wheels/ and the manifest offline")
    g.add_argument("--relock", action="store_true", help="re-resolve PINS and rewrite the lock file")
    g.add_argument("--list", nargs=2, metavar=("PLATFORM", "PYTHON"), help="print wheel paths for one target")
    args = ap.parse_args(argv)
    os.chdir(REPO)
    if args.check:
        return cmd_check()
    if args.list:
        if args.list[0] not in PLATFORMS or args.list[1] not in PYTHON_VERSIONS:
            raise SystemExit(f"unknown target {args.list}; platforms {list(PLATFORMS)}, pythons {PYTHON_VERSIONS}")
        return cmd_list(*args.list)
    return cmd_fetch(args.relock)


if __name__ == "__main__":
    sys.exit(main())
