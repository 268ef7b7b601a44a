"""The one compilation setting of every kernel (numba, cached on disk), and the cache's guard.

numba's on-disk cache (``cache=True``) is keyed by each function's own source file:
a kernel that inlines a kernel of *another* module would keep its stale machine code
after that other module changed. So every kernel module imports this one first, and
this module empties the package's cache whenever the digest of the package's sources
differs from the one stamped beside the cache (:func:`check_cache`): a changed or
upgraded package compiles anew once, an unchanged one loads its machine code.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numba

__all__ = ["cache_dirs", "check_cache", "kernel", "sources_digest"]

F = TypeVar("F", bound=Callable[..., Any])

_HERE = Path(__file__).resolve().parent
_STAMP = "swarmocp-kernels.stamp"


def sources_digest() -> str:
    """SHA-256 of the package's kernel sources (every ``*.py`` here, by name)."""
    h = hashlib.sha256()
    for path in sorted(_HERE.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def cache_dirs() -> list[Path]:
    """Where numba may keep this package's cache: ``__pycache__`` beside the sources, and
    the mirror of this folder under ``NUMBA_CACHE_DIR`` when that is set."""
    dirs = [_HERE / "__pycache__"]
    if numba.config.CACHE_DIR:
        dirs.append(Path(numba.config.CACHE_DIR) / _HERE.relative_to(_HERE.anchor))
    return dirs


def check_cache() -> None:
    """Empty the kernels' cache if the sources changed since it was written (see module)."""
    digest = sources_digest()
    for d in cache_dirs():
        stamp = d / _STAMP
        try:
            if stamp.read_text() == digest:
                continue
        except OSError:
            pass
        try:
            for f in list(d.glob("*.nbi")) + list(d.glob("*.nbc")):
                f.unlink(missing_ok=True)
            d.mkdir(parents=True, exist_ok=True)
            tmp = d / f"{_STAMP}.{os.getpid()}"
            tmp.write_text(digest)
            os.replace(tmp, stamp)
        except OSError:  # a read-only install: numba falls back to its own locations
            continue


def kernel(fn: F) -> F:
    """Compile ``fn`` with numba in nopython mode, cached on disk (one compilation per
    machine and signature), without fast-math (IEEE semantics: the kernels' results are
    bounds and must round as written)."""
    return numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")(fn)


check_cache()
