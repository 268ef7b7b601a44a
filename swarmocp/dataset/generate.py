"""Generate a ground-truth dataset: parallel, resumable, reproducible from a seed.

Work is split into chunks of samples. Finished chunks go first to a journal
directory beside the output (``PATH.journal/``, one small ``.npz`` per chunk,
each written to a temporary name and renamed), and every ``checkpoint_s``
seconds the whole HDF5 file is rewritten atomically from the file's previous
contents plus the journal. So whenever the process dies — Ctrl-C, SIGKILL, a
crash — ``PATH`` is a complete readable file, at most the chunks in flight are
lost, and running the same command again resumes. The journal is removed when
the dataset is complete.

Every sample's result depends only on its initial state (drawn up front from
the seed) and the solver options, so 1 worker, ``K`` workers and a Dask
cluster write identical datasets (timings aside). With the ``dirichlet``
sampler sample ``i``'s state depends only on ``(seed, i)``
(:func:`dataset_states`), so rerunning with a larger ``n`` extends a finished
or partial file: its first samples stay exactly as they were.

One run writes a file at a time: a run holds an exclusive OS lock on
``PATH.lock`` (:class:`DatasetLock`) from before it reads ``PATH`` until it has
written it for the last time; a second run on the same ``PATH`` is refused
with a clear message, and a killed run's lock is released by the kernel.
Everything that can be checked (parameters, solver options, the output
directory, the Dask scheduler) is checked before any file is created.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
import zipfile
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_path
from .._workers import limit_threads, stop_pool
from ..game import SwarmGame
from ..states import SAMPLERS, sample_states
from .format import (
    ALTERNATIVE_FIELDS,
    FORMAT_NAME,
    FORMAT_VERSION,
    load_dataset,
    read_meta,
    write_dataset,
)
from .sample import solve_chunk

__all__ = ["PARAMETER_KEYS", "SUMMARY_VERSION", "DatasetLock", "check_solver_options",
           "dataset_states", "generate_dataset", "journal_path", "lock_path"]

#: Metadata that defines a dataset; a rerun with any of these changed is refused
#: (except a larger ``n`` with a sampler whose states do not depend on ``n``: it extends).
PARAMETER_KEYS = ("game_toml", "sampler", "seed", "n", "grid_intervals", "options")
#: Samplers whose first ``k`` states are the same for every ``n >= k`` (datasets can grow).
EXTENSIBLE_SAMPLERS = ("dirichlet",)
#: Version of the summary dictionary (``swarmocp dataset --json``; docs/outputs.md).
SUMMARY_VERSION = 1


def journal_path(out: Path) -> Path:
    return out.with_name(out.name + ".journal")


def lock_path(out: Path) -> Path:
    return out.with_name(out.name + ".lock")


def dataset_states(n_vertices: int, n: int, seed: int, sampler: str
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The dataset's initial states: sample ``i`` depends only on ``(seed, i)`` for dirichlet.

    Dirichlet draws both swarms of sample 0, then both of sample 1, ... so a
    dataset regenerated with a larger ``n`` keeps its first samples. The ``lhs``
    and ``grid`` samplers spread their ``n`` points jointly (:func:`sample_states`),
    so their states depend on ``n``.
    """
    if sampler == "dirichlet":
        x = np.random.default_rng(seed).dirichlet(np.ones(n_vertices), size=(n, 2))
        return np.ascontiguousarray(x[:, 0]), np.ascontiguousarray(x[:, 1])
    return sample_states(n_vertices, n, seed=seed, method=sampler)


def check_solver_options(game: SwarmGame, options: Any, name: str = "`options`"
                         ) -> dict[str, Any]:
    """Refuse options :func:`swarmocp.solve_open_loop` would refuse (before any work)."""
    from ..groundtruth import _solve

    if not isinstance(options, dict):
        raise ValueError(f"{name} must be a dict of solve_open_loop options; got {options!r}")
    opts = dict(options)
    method = opts.pop("method", "shooting")
    try:
        _solve._check_options(game, method, opts)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{name}: {exc}") from None
    return dict(options)


class DatasetLock:
    """An exclusive OS lock on ``PATH.lock``, held while a run writes ``PATH``.

    ``fcntl.flock`` (``msvcrt.locking`` on Windows): the kernel releases it when
    the holder dies, even by SIGKILL, so a killed run never leaves it stuck.
    The lock file is removed on release.
    """

    def __init__(self, out: Path):
        self.out = Path(out)
        self.path = lock_path(self.out)
        self._fd: int | None = None

    def acquire(self) -> DatasetLock:
        busy = ValueError(f"another swarmocp run is writing {str(self.out)!r} (lock "
                          f"{str(self.path)!r}); wait for it or choose another --out")
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                _lock_fd(fd)
            except OSError:
                os.close(fd)
                raise busy from None
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:  # not a lock file a finishing holder unlinked meanwhile
                os.truncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                self._fd = fd
                return self
            os.close(fd)

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)  # still holding it: nobody else owns this file
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DatasetLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def _lock_fd(fd: int) -> None:
    try:
        import fcntl
    except ImportError:  # Windows
        import msvcrt

        msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        return
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)


class _Store:
    """The dataset's arrays while it is being generated."""

    def __init__(self, game: SwarmGame, x1: np.ndarray, x2: np.ndarray, grid: np.ndarray):
        n, M, E, G1 = x1.shape[0], game.n_vertices, game.n_edges, grid.size
        nan = np.nan
        self.a: dict[str, np.ndarray] = {
            "t": grid, "x1_0": x1, "x2_0": x2, "done": np.zeros(n, bool),
            "status": np.full(n, -1, np.int16), "success": np.zeros(n, bool),
            "certified": np.zeros(n, bool), "payoffs": np.full((n, 2), nan),
            "nash_gap": np.full(n, nan), "nash_gap_bound": np.full(n, nan),
            "certificate": np.array([""] * n, dtype=object), "solve_time_s": np.full(n, nan),
            "message": np.array([""] * n, dtype=object),
            "equilibrium": np.array(["none"] * n, dtype=object),
            "x1": np.full((n, G1, M), nan), "x2": np.full((n, G1, M), nan),
            "lam1": np.full((n, G1, M), nan), "lam2": np.full((n, G1, M), nan),
            "u1": np.full((n, G1, E), nan), "u2": np.full((n, G1, E), nan),
        }
        self.sched: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = [
            (np.zeros(0), np.zeros((0, E)), np.zeros((0, E))) for _ in range(n)]
        # per sample: its non-selected certified pure equilibria, as a list of dicts
        self.alts: list[list[dict[str, np.ndarray]]] = [[] for _ in range(n)]
        self.shape = (G1, M, E)

    def put(self, rec: dict[str, Any]) -> None:
        i = int(rec["index"])
        for k in ("status", "success", "certified", "payoffs", "nash_gap", "solve_time_s",
                  "message", "equilibrium", "x1", "x2", "lam1", "lam2", "u1", "u2"):
            self.a[k][i] = rec[k]
        self.a["nash_gap_bound"][i] = rec.get("nash_gap_bound", np.nan)
        self.a["certificate"][i] = str(rec.get("certificate", "unaudited"))
        self.sched[i] = (np.asarray(rec["schedule_times"], float),
                         np.asarray(rec["schedule_u1"], float).reshape(-1, self.a["u1"].shape[2]),
                         np.asarray(rec["schedule_u2"], float).reshape(-1, self.a["u1"].shape[2]))
        self.alts[i] = _split_alternatives(rec, self.shape)
        self.a["done"][i] = True

    def load_file(self, path: Path) -> None:
        """Take the finished samples of ``path`` (its ``n`` may be smaller: the first rows)."""
        ds = load_dataset(path)
        m = ds.n
        if not (np.array_equal(ds.x1_0, self.a["x1_0"][:m]) and np.array_equal(
                ds.x2_0, self.a["x2_0"][:m])):
            raise ValueError(f"{str(path)!r}: stored initial states differ from those drawn from "
                             "the seed; use --overwrite to regenerate")
        for k in self.a:
            if k not in ("t", "x1_0", "x2_0"):
                self.a[k][:m] = np.asarray(getattr(ds, k), dtype=self.a[k].dtype)
        for i in np.flatnonzero(ds.done):
            sch = ds.schedule(int(i))
            if sch is not None:
                self.sched[i] = (np.array(sch.times), np.array(sch.u1), np.array(sch.u2))
        alt = ds.alternatives
        for j, i in enumerate(alt["sample"]):
            sch = ds.alternative_schedule(j)
            self.alts[int(i)].append({
                **{k: np.array(alt[k][j]) for k in ALTERNATIVE_FIELDS},
                "times": np.array(sch.times), "su1": np.array(sch.u1),
                "su2": np.array(sch.u2)})

    def arrays(self) -> dict[str, np.ndarray]:
        a = dict(self.a)
        E = a["u1"].shape[2]
        lens = [s[0].size for s in self.sched]
        a["schedule_offsets"] = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
        a["schedule_u_offsets"] = np.concatenate(
            [[0], np.cumsum([s[1].shape[0] for s in self.sched])]).astype(np.int64)
        a["schedule_times"] = (np.concatenate([s[0] for s in self.sched]) if sum(lens)
                               else np.zeros(0))
        for j, key in ((1, "schedule_u1"), (2, "schedule_u2")):
            rows = [s[j] for s in self.sched if s[j].size]
            a[key] = np.concatenate(rows) if rows else np.zeros((0, E))
        flat = [(i, r) for i, rs in enumerate(self.alts) for r in rs]
        G1, M, _ = self.shape
        a["alt_sample"] = np.array([i for i, _ in flat], np.int64)
        for k in ALTERNATIVE_FIELDS:
            if k == "payoffs":
                a["alt_payoffs"] = np.array([r[k] for _, r in flat], float).reshape(-1, 2)
            elif k == "nash_gap":
                a["alt_nash_gap"] = np.array([r[k] for _, r in flat], float).reshape(-1)
            else:
                w = E if k.startswith("u") else M
                a[f"alt_{k}"] = np.array([r[k] for _, r in flat], float).reshape(-1, G1, w)
        a["alt_schedule_offsets"] = np.concatenate(
            [[0], np.cumsum([r["times"].size for _, r in flat])]).astype(np.int64)
        a["alt_schedule_u_offsets"] = np.concatenate(
            [[0], np.cumsum([r["su1"].shape[0] for _, r in flat])]).astype(np.int64)
        a["alt_schedule_times"] = (np.concatenate([r["times"] for _, r in flat]) if flat
                                   else np.zeros(0))
        for key, name in (("alt_schedule_u1", "su1"), ("alt_schedule_u2", "su2")):
            a[key] = (np.concatenate([r[name] for _, r in flat]) if flat
                      else np.zeros((0, E)))
        return a


def _split_alternatives(rec: dict[str, Any], shape: tuple[int, int, int]
                        ) -> list[dict[str, np.ndarray]]:
    """A worker record's stacked ``alt_*`` arrays as one dict per alternative equilibrium."""
    if "alt_payoffs" not in rec:
        return []
    E = shape[2]
    lens = np.asarray(rec["alt_schedule_len"], np.int64).reshape(-1)
    times = np.asarray(rec["alt_schedule_times"], float).reshape(-1)
    su1 = np.asarray(rec["alt_schedule_u1"], float).reshape(-1, E)
    su2 = np.asarray(rec["alt_schedule_u2"], float).reshape(-1, E)
    out, t0, u0 = [], 0, 0
    for j, n_t in enumerate(lens):
        n_u = int(n_t) - 1
        item = {k: np.array(np.asarray(rec[f"alt_{k}"])[j]) for k in ALTERNATIVE_FIELDS}
        item.update(times=times[t0:t0 + n_t], su1=su1[u0:u0 + n_u], su2=su2[u0:u0 + n_u])
        out.append(item)
        t0, u0 = t0 + int(n_t), u0 + n_u
    return out


# ---------------------------------------------------------------------- journal
def _journal_write(jdir: Path, records: list[dict[str, Any]]) -> Path:
    name = f"chunk-{int(records[0]['index']):08d}-{os.getpid()}-{time.monotonic_ns()}"
    flat: dict[str, Any] = {}
    for j, r in enumerate(records):
        for k, v in r.items():
            flat[f"{j}/{k}"] = np.asarray(v)
    final = jdir / f"{name}.npz"
    with atomic_path(final, suffix=".npz") as tmp:
        np.savez(tmp, n=np.asarray(len(records)), **flat)
    return final


def _journal_read(jdir: Path) -> Iterator[tuple[Path, list[dict[str, Any]]]]:
    for p in sorted(jdir.glob("chunk-*.npz")):
        try:
            with np.load(p, allow_pickle=False) as z:
                n = int(z["n"])
                recs = []
                for j in range(n):
                    r = {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith(f"{j}/")}
                    for s in ("message", "equilibrium", "certificate"):
                        if s in r:
                            r[s] = str(r[s])
                    recs.append(r)
        except (OSError, ValueError, KeyError, zipfile.BadZipFile):
            continue  # a torn write cannot happen (rename), but never trust a journal blindly
        yield p, recs


# ---------------------------------------------------------------------- execution
def _chunks(indices: np.ndarray, size: int) -> list[np.ndarray]:
    return [indices[i:i + size] for i in range(0, indices.size, size)]


def _run_serial(tasks, submit_args):
    for task in tasks:
        yield solve_chunk(*submit_args(task))


def _run_pool(tasks, submit_args, workers: int):
    # forkserver: workers fork from a clean server process that has already imported the
    # solver, so they start in milliseconds without inheriting this process's threads.
    ctx = get_context("forkserver")
    ctx.set_forkserver_preload(["swarmocp.dataset.sample", "swarmocp.groundtruth"])
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                             initializer=limit_threads) as pool:
        pending = set()
        it = iter(tasks)
        try:
            for task in it:
                pending.add(pool.submit(solve_chunk, *submit_args(task)))
                if len(pending) >= 2 * workers:
                    break
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
                    nxt = next(it, None)
                    if nxt is not None:
                        pending.add(pool.submit(solve_chunk, *submit_args(nxt)))
        except BaseException:
            for fut in pending:
                fut.cancel()
            stop_pool(pool)
            raise


def _dask_client(address: str, timeout: str = "20s"):
    """Connect before anything is written (an unreachable scheduler leaves no files)."""
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("--scheduler needs dask.distributed: pip install 'swarmocp[dask]'"
                         ) from None
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ValueError(f"--scheduler {address!r}: cannot connect to the Dask scheduler: "
                         f"{exc}") from None


def _run_dask(tasks, submit_args, client):
    from distributed import as_completed

    try:
        futures = [client.submit(solve_chunk, *submit_args(t), pure=False) for t in tasks]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        client.close()


# ---------------------------------------------------------------------- entry point
def generate_dataset(
    game: SwarmGame,
    out: str | Path,
    *,
    n: int,
    seed: int = 0,
    sampler: str = "dirichlet",
    workers: int | None = None,
    scheduler: str | None = None,
    overwrite: bool = False,
    options: dict[str, Any] | None = None,
    grid_intervals: int = 100,
    chunk_size: int | None = None,
    checkpoint_s: float = 30.0,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Solve ``n`` initial states and write (or resume) the dataset at ``out``.

    Parameters
    ----------
    game : SwarmGame
    out : path
        The HDF5 file, used exactly as given (no extension added).
    n, seed, sampler
        Initial states ``sample_states(M, n, seed=seed, method=sampler)``.
    workers : int, optional
        Local worker processes (default: all cores). Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:port``); the
        chunks run on its workers instead of local processes.
    overwrite : bool
        Replace an existing file made with other parameters (otherwise refused).
    options : dict
        Keyword options for :func:`swarmocp.solve_open_loop` (stored in the file).
    grid_intervals : int
        The common time grid has ``grid_intervals + 1`` points on ``[0, T]``.
    chunk_size : int, optional
        Samples per unit of work (default: chosen from ``n`` and the workers).
    checkpoint_s : float
        Seconds between atomic rewrites of ``out``.
    progress : bool, optional
        Progress bar on stderr (default: when stderr is a terminal).

    Returns
    -------
    dict
        The summary (docs/outputs.md, "dataset summary"): ``version``, what the
        file holds (``n``, ``done``, ``not_solved``, ``complete``, ``succeeded``,
        ``certified``, ``certificates``, ``failed_by_status`` with lower-case status
        names, ``mean_payoffs`` of the certified samples, ``median_solve_s``,
        ``alternatives``, ``samples_with_alternatives``) and what this run did
        (``solved``, ``resumed``: samples found already done, ``extended_from``:
        the file's previous ``n`` when a larger ``n`` extended it, ``wall_s``,
        ``samples_per_s``: NaN when nothing was solved, ``out``).

    Raises
    ------
    ValueError
        Before any work: bad parameters or solver ``options``, an unwritable
        ``out``, a file made with other parameters (a larger ``n`` extends a
        ``dirichlet`` dataset instead), an unreachable ``scheduler``, or another
        run holding the file's lock (``PATH.lock``).
    """
    t_start = time.perf_counter()
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"`n` must be a positive integer; got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"`seed` must be a non-negative integer; got {seed!r}")
    if sampler not in SAMPLERS:
        raise ValueError(f"`sampler` must be one of {SAMPLERS}; got {sampler!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ValueError(f"`workers` must be a positive integer; got {workers!r}")
    if not isinstance(grid_intervals, int) or grid_intervals < 1:
        raise ValueError(f"`grid_intervals` must be a positive integer; got {grid_intervals!r}")
    if isinstance(checkpoint_s, bool) or not isinstance(checkpoint_s, int | float) or not (
            checkpoint_s >= 0):
        raise ValueError(f"`checkpoint_s` must be a number >= 0; got {checkpoint_s!r}")
    out = Path(out)
    if out.exists() and out.is_dir():
        raise ValueError(f"--out {str(out)!r} is a directory; give a file path")
    if not out.parent.exists():
        raise ValueError(f"--out {str(out)!r}: directory {str(out.parent)!r} does not exist")
    if not os.access(out.parent, os.W_OK):
        raise ValueError(f"--out {str(out)!r}: directory {str(out.parent)!r} is not writable")
    options = check_solver_options(game, options or {})
    workers = workers or os.cpu_count() or 1

    from .._version import __version__

    meta = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION,
            "swarmocp_version": __version__, "game_toml": game.to_toml(), "game_name": game.name,
            "alpha": game.alpha, "horizon": game.horizon, "n_vertices": game.n_vertices,
            "n_edges": game.n_edges, "sampler": sampler, "seed": int(seed), "n": int(n),
            "grid_intervals": int(grid_intervals), "options": options}
    x1, x2 = dataset_states(game.n_vertices, int(n), int(seed), sampler)
    grid = np.linspace(0.0, game.horizon, grid_intervals + 1)
    store = _Store(game, x1, x2, grid)
    jdir = journal_path(out)
    client = _dask_client(scheduler) if scheduler is not None else None
    lock = DatasetLock(out)
    try:
        lock.acquire()
    except BaseException:
        if client is not None:
            client.close()
        raise
    try:
        return _generate_locked(
            game, out, meta, store, jdir, x1, x2, grid, n=int(n), workers=workers,
            client=client, overwrite=overwrite, chunk_size=chunk_size, checkpoint_s=checkpoint_s,
            progress=progress, t_start=t_start)
    finally:
        lock.release()
        if client is not None:
            client.close()


def _check_resumable(out: Path, meta: dict[str, Any]) -> None:
    """Refuse to resume (or extend) ``out`` unless it was made with the same parameters."""
    old = read_meta(out)  # raises a clear ValueError for foreign/corrupt files
    version = int(old.get("format_version", 1))
    if version < FORMAT_VERSION:
        raise ValueError(f"{str(out)!r} was written in dataset format version {version} (this "
                         f"swarmocp writes version {FORMAT_VERSION}) and cannot be resumed or "
                         "extended; it still loads for reading; use --overwrite to regenerate")
    changed = [k for k in PARAMETER_KEYS if k != "n" and _norm(old.get(k)) != _norm(meta[k])]
    if changed:
        raise ValueError(f"{str(out)!r} holds a dataset with different parameters "
                         f"({', '.join(changed)}); use --overwrite to replace it")
    old_n, new_n = int(old.get("n", 0)), int(meta["n"])
    if new_n < old_n:
        raise ValueError(f"{str(out)!r} holds a dataset with different parameters (n: the file "
                         f"has {old_n} samples, -n is {new_n}; a dataset never shrinks); give "
                         f"-n {old_n} or more, or use --overwrite to replace it")
    if new_n > old_n and meta["sampler"] not in EXTENSIBLE_SAMPLERS:
        raise ValueError(f"{str(out)!r} holds a dataset with different parameters (n: {old_n} "
                         f"-> {new_n}); the {meta['sampler']!r} sampler spreads its states over "
                         f"all n, so the dataset cannot be extended (samplers that can: "
                         f"{', '.join(EXTENSIBLE_SAMPLERS)}); use --overwrite to replace it")


def _generate_locked(game, out, meta, store, jdir, x1, x2, grid, *, n, workers, client,
                     overwrite, chunk_size, checkpoint_s, progress, t_start) -> dict[str, Any]:
    existed = out.exists()
    jdir_existed = jdir.exists()
    extended_from = None
    if existed and not overwrite:
        _check_resumable(out, meta)
        store.load_file(out)
        old_n = int(read_meta(out)["n"])
        extended_from = old_n if old_n < n else None
    elif overwrite and jdir.exists():
        shutil.rmtree(jdir)
        jdir_existed = False
    from_journal = 0
    for _, recs in _journal_read(jdir) if jdir.exists() else ():
        for r in recs:
            if int(r["index"]) < n and not store.a["done"][int(r["index"])]:
                store.put(r)
                from_journal += 1
    resumed = int(store.a["done"].sum())

    todo = np.flatnonzero(~store.a["done"])
    size = chunk_size or max(1, min(4, math.ceil(todo.size / (8 * workers)) if todo.size else 1))
    tasks = _chunks(todo, size)
    game_toml = game.to_toml()

    def submit_args(idx: np.ndarray):
        return (game_toml, idx.tolist(), x1[idx], x2[idx], meta["options"], grid)

    if client is not None:
        runner = _run_dask(tasks, submit_args, client)
    elif workers == 1 or not tasks:
        runner = _run_serial(tasks, submit_args)
    else:
        runner = _run_pool(tasks, submit_args, min(workers, max(1, len(tasks))))

    from tqdm.auto import tqdm

    bar = tqdm(total=int(n), initial=resumed, unit="sample", desc=f"dataset {game.name}",
               disable=not (sys.stderr.isatty() if progress is None else progress),
               file=sys.stderr, dynamic_ncols=True, smoothing=0.1)
    journal_files: list[Path] = []
    last_ckpt = time.perf_counter()
    solved = 0

    def checkpoint() -> None:
        write_dataset(out, meta, store.arrays())
        for p in journal_files:
            p.unlink(missing_ok=True)
        journal_files.clear()

    try:
        for recs in runner:
            if solved == 0:
                jdir.mkdir(exist_ok=True)
            for r in recs:
                store.put(r)
            journal_files.append(_journal_write(jdir, recs))
            solved += len(recs)
            bar.update(len(recs))
            cert = int((store.a["done"] & store.a["certified"]).sum())
            bar.set_postfix(certified=cert, failed=int(store.a["done"].sum()) - cert,
                            refresh=False)
            if time.perf_counter() - last_ckpt > checkpoint_s:
                checkpoint()
                last_ckpt = time.perf_counter()
        if solved or from_journal or extended_from or not existed or overwrite:
            checkpoint()
    except BaseException:
        # Stop the workers first, wherever the interrupt landed: raised here, in this loop's
        # body (not at the runner's ``yield``), it would leave the suspended runner, and with
        # it the pool, alive until the runner is collected; the interpreter's exit then waits
        # for the running chunks (measured in CI: 19 s after a SIGTERM).
        runner.close()
        try:
            if solved or from_journal:
                checkpoint()  # keep what finished; the journal covers a failure here
            elif not jdir_existed:  # nothing new: leave the file as it was, no empty files
                shutil.rmtree(jdir, ignore_errors=True)
        finally:
            bar.close()
        raise
    bar.close()
    if bool(store.a["done"].all()):
        shutil.rmtree(jdir, ignore_errors=True)
    wall = time.perf_counter() - t_start
    summary = {"version": SUMMARY_VERSION, **load_dataset(out).summary()}
    summary.update(wall_s=wall, solved=solved,
                   samples_per_s=(solved / wall if solved and wall > 0 else float("nan")),
                   resumed=resumed, extended_from=extended_from, out=str(out))
    return summary


def _norm(v: Any) -> Any:
    """Compare metadata robustly across HDF5 round trips (numbers, JSON dicts)."""
    if isinstance(v, np.generic):
        v = v.item()
    return json.dumps(v, sort_keys=True, default=str)

