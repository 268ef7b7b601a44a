"""Run metadata that every benchmark result file embeds under its ``"meta"`` key.

A result file must say where its numbers came from without relying on its
name: the commit (and whether the working tree had uncommitted changes), the
host, the package versions, the time, the command line, the seed and the
configuration. ``run_metadata()`` collects that; it never imports torch (the
version is read from the installed distribution) and never fails: what it
cannot find is ``None``.

    from _meta import run_metadata
    result["meta"] = run_metadata(seed=args.seed, config=vars(args))
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

__all__ = ["run_metadata"]

_REPO = Path(__file__).resolve().parents[1]


def _git(*args: str) -> str | None:
    try:
        proc = subprocess.run(["git", "-C", str(_REPO), *args], capture_output=True, text=True,
                              timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() if proc.returncode == 0 else None


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def _version(dist: str) -> str | None:
    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


def run_metadata(*, seed: Any = None, config: dict[str, Any] | None = None) -> dict[str, Any]:
    """Commit, dirty flag, host, versions, UTC time, argv, seed and config of this run.

    Parameters
    ----------
    seed : any, optional
        The run's seed(s), as the script names them.
    config : dict, optional
        The run's configuration (e.g. ``vars(args)``); values that are not JSON
        types are stored as their ``str``.
    """
    status = _git("status", "--porcelain", "--untracked-files=no")
    return {
        "commit": _git("rev-parse", "HEAD"),
        "dirty": None if status is None else bool(status),
        "host": {
            "node": platform.node(),
            "platform": platform.platform(),
            "machine": platform.machine(),
            "cpu_count": os.cpu_count(),
            "cpu_model": _cpu_model(),
            "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
        },
        "versions": {
            "python": platform.python_version(),
            "swarmocp": _version("swarmocp"),
            "numpy": _version("numpy"),
            "scipy": _version("scipy"),
            "casadi": _version("casadi"),
            "torch": _version("torch"),
        },
        "utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "argv": list(sys.argv),
        "seed": _jsonable(seed),
        "config": _jsonable(config or {}),
    }
