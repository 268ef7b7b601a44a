"""The recipe's ground-truth cache: certified pools of a game, reused by content.

An entry is a dataset file written by :func:`swarmocp.dataset.generate_dataset`
under ``CACHE/pools/<name>-<key>.h5``. The key hashes everything that defines
the samples except their number: the game's canonical TOML, the sampler and
its seed, the time grid, the normalized solver options, the dataset format
version, the swarmocp version and :data:`CACHE_VERSION`. The number is not in
the key because the ``dirichlet`` sampler makes sample ``i`` depend only on
``(seed, i)``: an entry with at least ``n`` samples serves any request for
``n`` (its first ``n`` are used) and a larger request extends it in place.

A recipe (:func:`pinn.train_recipe`) asks for two entries per game: its
evaluation pool (seed ``pool_seed``, the recipe's solver options) and its
training pool (another seed, the options with ``prove=False`` unless the recipe
says ``train_prove``). Since the options are in the key (and compared with the
entry's stored options before use), a proved and a searched entry never share
a key, and an entry is never reused for the other kind.

Safety:

* **Stale entries.** A changed game (graph, bounds, alpha, horizon, name) or
  option gives another key, so another file; before use the entry's stored
  metadata is compared with the request as well (a renamed or hand-copied
  file is refused and rebuilt).
* **Corrupt or partial entries.** A finished entry gets a sidecar
  ``.sha256`` of its bytes, written after the file is complete; an entry
  whose digest does not match, that does not open, or that is incomplete is
  removed and regenerated (an interrupted generation resumes from its own
  journal instead, which :func:`generate_dataset` keeps crash-safe).
* **Concurrent runs.** The whole check-generate-digest sequence runs under
  an exclusive OS lock on ``ENTRY.recipe.lock``; a second run waits for the
  first and then finds a finished, verified entry.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from swarmocp._io import sha256_file

__all__ = ["CACHE_VERSION", "PoolInfo", "cache_key", "default_cache_dir", "ground_truth_pool"]

#: Bump when the meaning of a cache entry changes (what is stored, how it is split).
CACHE_VERSION = 1
SAMPLER = "dirichlet"


def default_cache_dir() -> Path:
    """``$SWARMOCP_CACHE``, else ``$XDG_CACHE_HOME/swarmocp``, else ``~/.cache/swarmocp``."""
    env = os.environ.get("SWARMOCP_CACHE", "").strip()
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "swarmocp"


def _identity(game: Any, seed: int, grid_intervals: int, options: dict[str, Any]
              ) -> dict[str, Any]:
    from swarmocp._version import __version__
    from swarmocp.dataset.format import FORMAT_VERSION
    from swarmocp.dataset.generate import check_solver_options

    return {"cache_version": CACHE_VERSION, "format_version": FORMAT_VERSION,
            "swarmocp_version": __version__, "game_toml": game.to_toml(), "sampler": SAMPLER,
            "seed": int(seed), "grid_intervals": int(grid_intervals),
            "options": check_solver_options(game, dict(options))}


def cache_key(game: Any, *, seed: int, grid_intervals: int = 100,
              options: dict[str, Any] | None = None) -> str:
    """Hex SHA-256 of the canonical JSON of what defines a pool's samples (not their number)."""
    ident = _identity(game, seed, grid_intervals, options or {})
    return hashlib.sha256(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()


def _slug(name: str) -> str:
    s = "".join(c if c.isalnum() or c in "-_." else "_" for c in name)[:40]
    return s or "game"


class PoolInfo(dict):
    """What :func:`ground_truth_pool` did: ``path``, ``key``, ``reused``, ``rebuilt`` (why),
    ``extended_from``, ``n`` (samples in the entry), ``wall_s``, ``cpu_s``, ``waited_s``."""


def _valid(path: Path, digest: Path, ident: dict[str, Any], n: int) -> str | None:
    """``None`` if the entry may be used for ``n`` samples, else why not."""
    from swarmocp.dataset.format import read_meta

    if not path.exists():
        return "missing"
    try:
        want = digest.read_text().split()[0]
    except (OSError, IndexError):
        return "no digest (unfinished or foreign file)"
    if sha256_file(path) != want:
        return "digest mismatch (corrupted file)"
    try:
        meta = read_meta(path)
    except (ValueError, OSError) as exc:
        return f"unreadable ({exc})"
    for k in ("game_toml", "sampler", "seed", "grid_intervals", "options", "format_version"):
        a, b = meta.get(k), ident[k]
        if json.dumps(a, sort_keys=True, default=str) != json.dumps(b, sort_keys=True,
                                                                   default=str):
            return f"stored {k} differs from the request"
    if int(meta.get("n", 0)) < n:
        return f"holds {int(meta.get('n', 0))} samples, {n} needed"
    return None


def _remove(path: Path) -> None:
    import shutil

    from swarmocp.dataset.generate import journal_path

    path.unlink(missing_ok=True)
    shutil.rmtree(journal_path(path), ignore_errors=True)


def _wait_lock(entry: Path, log: Any) -> tuple[Any, float]:
    from swarmocp.dataset.generate import DatasetLock

    lock = DatasetLock(entry.with_name(entry.name + ".recipe"))
    t0, said = time.perf_counter(), False
    while True:
        try:
            lock.acquire()
            return lock, time.perf_counter() - t0
        except ValueError:  # busy: another run fills this entry
            if not said:
                log(f"waiting for another run that writes {entry}")
                said = True
            time.sleep(1.0)


def ground_truth_pool(game: Any, n: int, *, seed: int = 0, grid_intervals: int = 100,
                      options: dict[str, Any] | None = None, cache_dir: str | Path | None = None,
                      workers: int | None = None, progress: bool | None = None,
                      log: Any = None, label: str = "") -> PoolInfo:
    """A verified cache entry with at least ``n`` certified-or-not samples of ``game``.

    Generated with :func:`swarmocp.dataset.generate_dataset` (parallel over
    ``workers`` processes, resumable) if missing, extended if too small, and
    rebuilt if corrupt. Returns a :class:`PoolInfo`; ``info["path"]`` is the file.
    ``label`` (e.g. which blocks the entry serves) ends the log lines.
    """
    from swarmocp.dataset import generate_dataset
    from swarmocp.dataset.format import read_meta

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"`n` (pool samples) must be a positive integer; got {n!r}")
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    root = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    pools = root / "pools"
    try:
        pools.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cache directory {str(root)!r} cannot be created: {exc}") from None
    ident = _identity(game, seed, grid_intervals, options or {})
    key = hashlib.sha256(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()
    entry = pools / f"{_slug(game.name)}-{key[:20]}.h5"
    tail = f" ({label})" if label else ""
    digest = entry.with_name(entry.name + ".sha256")
    info = PoolInfo(path=entry, key=key, reused=False, rebuilt=None, extended_from=None)
    t0, c0 = time.perf_counter(), _cpu()
    lock, waited = _wait_lock(entry, log)
    try:
        why = _valid(entry, digest, ident, n)
        if why is None:
            info.update(reused=True, n=int(read_meta(entry)["n"]))
            log(f"ground truth: reusing the cached pool {entry} ({info['n']} samples, "
                f"{n} used){tail}")
        else:
            has_digest = digest.exists()
            if has_digest and why.startswith("holds "):  # verified, only too small
                info["extended_from"] = int(read_meta(entry)["n"])
            elif entry.exists() and (has_digest or not _resumable(entry, ident)):
                info["rebuilt"] = why
                log(f"ground truth: cached pool {entry} is not usable ({why}); rebuilding it")
                _remove(entry)
            elif entry.exists():
                log(f"ground truth: resuming the unfinished pool {entry}{tail}")
            digest.unlink(missing_ok=True)  # the file changes from here on
            log(f"ground truth: solving {n} states of {game.name!r} into {entry}{tail}")
            kw = dict(n=n, seed=seed, sampler=SAMPLER, workers=workers,
                      options=ident["options"], grid_intervals=grid_intervals,
                      progress=progress)
            try:
                generate_dataset(game, entry, **kw)
            except (OSError, KeyError) as exc:  # an unfinished file too damaged to resume
                if info["extended_from"] is not None or not entry.exists():
                    raise
                info["rebuilt"] = f"unfinished file could not be resumed ({exc})"
                log(f"ground truth: {info['rebuilt']}; rebuilding {entry}")
                _remove(entry)
                generate_dataset(game, entry, **kw)
            from swarmocp._io import atomic_write_text

            atomic_write_text(digest, f"{sha256_file(entry)}  {entry.name}\n")
            info["n"] = n
    finally:
        lock.release()
    info.update(wall_s=time.perf_counter() - t0, cpu_s=_cpu() - c0, waited_s=waited)
    return info


def _resumable(entry: Path, ident: dict[str, Any]) -> bool:
    """An unfinished entry (no digest yet) that ``generate_dataset`` can resume."""
    from swarmocp.dataset.format import read_meta

    try:
        meta = read_meta(entry)
    except (ValueError, OSError):
        return False
    return all(json.dumps(meta.get(k), sort_keys=True, default=str)
               == json.dumps(ident[k], sort_keys=True, default=str)
               for k in ("game_toml", "sampler", "seed", "grid_intervals", "options",
                         "format_version"))


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the dataset workers)."""
    import resource

    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime
