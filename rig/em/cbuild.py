"""Building the flight code in C: the thesis listings transcribed in ``rig/em/c/``, or a lab's own sources with the
same ``fswstate.h`` names, compiled by the system C compiler into a shared library the EM process loads.

The library is cached by the hash of its sources and flags (``$TSAT_FSW_CACHE``, else ``~/.cache/tsat-hil``), so
set-up (``.ci/setup``, ``python -m rig.em.cbuild``) builds it once and a changed source rebuilds on first use.
Flags keep IEEE arithmetic as written: no fast-math and no fused multiply-add contraction, so the C and the
Python port round alike.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

LISTING_SRC = Path(__file__).with_name("c")
LAYOUT = LISTING_SRC / "fswstate_layout.c"  # testbed glue, compiled with every flight source set
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math", "-Wall")


class FswBuildError(RuntimeError):
    """The flight code cannot be built or loaded; the message names the cause and the fix."""


def cache_dir() -> Path:
    root = os.environ.get("TSAT_FSW_CACHE") or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") \
        / "tsat-hil"
    return Path(root)


def sources(src: Path) -> list[Path]:
    """The C files of a flight source folder (its own fswstate_layout.c, if any, is replaced by the testbed's)."""
    if not src.is_dir():
        raise FswBuildError(f"{src}: not a folder of flight C sources")
    files = sorted(p for p in src.glob("*.c") if p.name != LAYOUT.name)
    if not files:
        raise FswBuildError(f"{src}: no .c files")
    if not (src / "fswstate.h").is_file():
        raise FswBuildError(f"{src}: no fswstate.h (the flight code's state struct, A.8 names)")
    return files


def compiler(cc: str | None = None) -> str:
    """The C compiler: ``cc`` given, else ``$CC``, else ``cc``, else ``gcc`` (what .ci/setup installs)."""
    return cc or os.environ.get("CC") or ("cc" if shutil.which("cc") else "gcc")


def library_path(src: Path = LISTING_SRC, cc: str | None = None) -> Path:
    """Path of the cached library for these sources (built or not)."""
    cc = compiler(cc)
    h = hashlib.sha256(" ".join((cc, *CFLAGS)).encode())
    for f in (*sources(src), LAYOUT, *sorted(src.glob("*.h"))):
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    return cache_dir() / f"libtsatfsw-{h.hexdigest()[:16]}.so"


def build(src: Path = LISTING_SRC, cc: str | None = None) -> Path:
    """The shared library of the flight sources in ``src``, compiled now unless already cached."""
    src = Path(src)
    out = library_path(src, cc)
    if out.is_file():
        return out
    cc = compiler(cc)
    if shutil.which(cc) is None:
        raise FswBuildError(f"no C compiler ({cc!r} not found): install gcc (.ci/setup does) or run --fsw python")
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=out.parent)
    os.close(fd)
    cmd = [cc, *CFLAGS, "-I", str(src), "-o", tmp, *map(str, sources(src)), str(LAYOUT), "-lm"]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if res.returncode != 0:
            msg = (res.stderr or res.stdout).strip().splitlines()
            first = next((line for line in msg if " error: " in line), msg[0] if msg else "no output")
            raise FswBuildError(f"{src}: the flight code does not compile: {first.strip()}"
                                f"{f' (+{len(msg) - 1} more lines: {cc} {src}/*.c)' if len(msg) > 1 else ''}")
        os.replace(tmp, out)  # atomic: concurrent builds of the same sources end with one good file
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rig.em.cbuild", description=__doc__.split("\n\n")[0])
    ap.add_argument("--src", type=Path, default=LISTING_SRC, help="flight C sources (default: the thesis listings)")
    args = ap.parse_args(argv)
    try:
        print(build(args.src))
    except FswBuildError as exc:
        print(f"rig.em.cbuild: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
