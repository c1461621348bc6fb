"""Keep numba's on-disk caches of fjr-pin's kernels consistent with their sources.

numba's ``cache=True`` invalidates a cached function when *its own* source file
changes, not when a function it calls from another module does: after an edit of
``friction.py`` alone, ``plant.py``'s cached step would still run the old friction
law, silently. Every package with kernels that call across modules declares its
kernel files here (:func:`register_kernel_files`; fjr_pin's own below, the
``observers`` package in its ``__init__``); when the fingerprint of a package's
files differs from the one stamped beside their caches, those modules' cached kernels
(``__pycache__/<module>.*.nbi|nbc``) are deleted before anything is compiled or
loaded. fjr_pin knows no other package by path: a package registers itself.
"""

from __future__ import annotations

import hashlib
import os
import sys
import threading
import time
from collections.abc import Iterable
from contextlib import contextmanager
from pathlib import Path

_PKG = Path(__file__).resolve().parent.parent  # the fjr_pin package folder
#: fjr_pin's modules whose numba kernels call kernels of another module (and those callees).
FJR_PIN_KERNEL_FILES = tuple(
    _PKG / name
    for name in (
        "model/kinetics.py",
        "physics/friction.py",
        "physics/plant.py",
        "physics/implicit.py",
        "physics/loads.py",
        "physics/contact.py",
        "control/controllers.py",
        "control/reactions.py",
        "loop/fast.py",
        "loop/step.py",
        "loop/sensors.py",
    )
)
#: Package name -> its registered kernel files.
_REGISTRY: dict[str, tuple[Path, ...]] = {}


def kernel_files() -> tuple[Path, ...]:
    """Every registered kernel file, package by package in registration order."""
    return tuple(p for paths in _REGISTRY.values() for p in paths)


def fingerprint(paths: Iterable[Path] | None = None) -> str:
    """SHA-256 (16 hex) over the contents of ``paths`` (default: every registered file)."""
    h = hashlib.sha256()
    for path in kernel_files() if paths is None else paths:
        h.update(path.name.encode())
        if path.exists():
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _cache_dirs(paths) -> list[Path]:
    dirs = {path.parent / "__pycache__" for path in paths}
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        dirs |= {Path(env) / p.parent.name / "__pycache__" for p in paths}
    return sorted(dirs)


def register_kernel_files(package: str, paths: Iterable) -> bool:
    """Declare ``package``'s kernel files and drop their numba caches if stale.

    Parameters
    ----------
    package : str
        The importable package name (e.g. ``"observers"``); it names the stamp file.
    paths : iterable of path-like
        Its modules whose ``njit(cache=True)`` kernels call kernels of another module,
        and those callees.

    Returns True when a source changed and the caches were dropped.
    """
    _REGISTRY[package] = tuple(Path(p).resolve() for p in paths)
    return refresh_stale_caches(package)


def refresh_stale_caches(package: str = "fjr_pin") -> bool:
    """Delete ``package``'s kernel caches if any of its kernel sources changed."""
    paths = _REGISTRY.get(package, ())
    if not paths:
        return False
    stamp_value = fingerprint(paths)
    pycache = paths[0].parent / "__pycache__"
    stamp = pycache / f"{package}_kernels.stamp"
    try:
        if stamp.exists() and stamp.read_text().strip() == stamp_value:
            return False
        stems = {p.stem for p in paths}
        for folder in _cache_dirs(paths):
            if not folder.is_dir():
                continue
            for f in folder.iterdir():
                if f.suffix in (".nbi", ".nbc") and f.name.split(".", 1)[0] in stems:
                    f.unlink(missing_ok=True)
        pycache.mkdir(exist_ok=True)
        stamp.write_text(stamp_value + "\n")
        return True
    except OSError:  # a read-only install: numba then caches elsewhere or not at all
        return False


register_kernel_files("fjr_pin", FJR_PIN_KERNEL_FILES)


_NOTICED: set[str] = set()


class _NoticeWatch:
    """One daemon thread per process that prints the notices of the blocks still open
    at their deadline (a timer thread per block cost ~0.15 ms of every run)."""

    def __init__(self):
        self.cond = threading.Condition()
        self.open: dict[int, tuple[float, str]] = {}  # token -> (deadline, message)
        self.thread: threading.Thread | None = None
        self.next = 0

    def enter(self, message: str, after: float) -> int:
        with self.cond:
            self.next += 1
            self.open[self.next] = (time.monotonic() + after, message)
            if self.thread is None or not self.thread.is_alive():
                self.thread = threading.Thread(
                    target=self._watch, name="fjr-pin notices", daemon=True
                )
                self.thread.start()
            self.cond.notify()
            return self.next

    def leave(self, token: int) -> None:
        with self.cond:
            self.open.pop(token, None)

    def _watch(self) -> None:
        with self.cond:
            while True:
                if not self.open:
                    self.cond.wait()
                    continue
                token, (deadline, message) = min(self.open.items(), key=lambda kv: kv[1][0])
                wait = deadline - time.monotonic()
                if wait > 0:
                    self.cond.wait(wait)
                    continue
                del self.open[token]
                if message not in _NOTICED:
                    print(message, file=sys.stderr, flush=True)
                    _NOTICED.add(message)


_WATCH = _NoticeWatch()
if hasattr(os, "register_at_fork"):  # a forked child has no watch thread, maybe a held lock
    os.register_at_fork(after_in_child=lambda: globals().update(_WATCH=_NoticeWatch()))


@contextmanager
def slow_notice(message: str, after: float = 1.0):
    """Print ``message`` on stderr once per process if the block takes over ``after`` [s]
    (numba compiling or loading kernels: a first run would otherwise say nothing)."""
    if message in _NOTICED:
        yield
        return
    watch = _WATCH
    token = watch.enter(message, after)
    try:
        yield
    finally:
        watch.leave(token)
