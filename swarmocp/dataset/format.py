"""The ground-truth dataset file: HDF5, self-describing, written atomically.

Why HDF5 (h5py): one portable file that h5py, h5dump, HDFView, MATLAB, Julia
and R read without this package, with typed arrays, attributes for the
metadata and compression. Crash safety comes from how it is written, not from
HDF5: every version of the file is written to ``PATH.tmp-<pid>`` and moved over
``PATH`` with an atomic rename, so ``PATH`` is always a complete, readable
file; samples finished since the last rewrite wait in a journal directory
(see :mod:`swarmocp.dataset.generate`). The layout is documented field by field
in ``docs/dataset.md``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .._io import atomic_path
from ..game import SwarmGame
from ..groundtruth import Status
from ..policy import OpenLoopSchedule

__all__ = ["ALTERNATIVE_FIELDS", "FORMAT_NAME", "FORMAT_VERSION", "UNAUDITED", "GroundTruthDataset",
           "load_dataset", "read_meta", "write_dataset"]

FORMAT_NAME = "swarmocp-ground-truth"
FORMAT_VERSION = 3
#: ``certificate`` of the samples of files written before format 3 (no audit recorded).
UNAUDITED = "unaudited"
#: Per-equilibrium fields of ``alternatives/`` (besides ``sample`` and the schedules).
ALTERNATIVE_FIELDS = ("payoffs", "nash_gap", "x1", "x2", "lam1", "lam2", "u1", "u2")
#: Per-sample fields that vary between runs (timings); excluded when comparing datasets.
TIMING_FIELDS = ("solve_time_s",)


@dataclass
class GroundTruthDataset:
    """A ground-truth dataset in memory (what :func:`load_dataset` returns).

    Per-sample arrays have ``n`` rows; trajectories live on the common grid
    ``t`` (``G+1`` points): ``x1, x2, lam1, lam2`` are ``(n, G+1, M)`` and
    ``u1, u2`` ``(n, G+1, E)`` (the piecewise-constant control sampled at the
    grid times, right-continuous). Rows not yet solved have ``done = False``;
    rows without a pure equilibrium hold NaN trajectories.

    ``alternatives`` holds the other certified pure equilibria the solver
    found for some samples (not selected; ``A`` rows in all): ``sample``
    ``(A,)`` is the row each belongs to, then ``payoffs``, ``nash_gap``,
    ``x1, x2, lam1, lam2, u1, u2`` shaped like the selected ones, and the
    exact schedules (:meth:`alternative_schedule`). Files of format version 1
    have none.

    ``nash_gap_bound`` (a proved upper bound on the Nash gap, NaN where there is
    none) and ``certificate`` (``"proved"``, ``"searched"`` or ``"none"``) come
    from the solver since format 3; earlier files load with NaN and
    ``"unaudited"`` for every finished sample. ``path`` is the file it was
    loaded from (``None`` if built in memory).
    """

    meta: dict[str, Any]
    t: np.ndarray
    x1_0: np.ndarray
    x2_0: np.ndarray
    done: np.ndarray
    status: np.ndarray
    message: np.ndarray
    success: np.ndarray
    certified: np.ndarray
    equilibrium: np.ndarray
    payoffs: np.ndarray
    nash_gap: np.ndarray
    solve_time_s: np.ndarray
    x1: np.ndarray
    x2: np.ndarray
    lam1: np.ndarray
    lam2: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    schedule_offsets: np.ndarray
    schedule_u_offsets: np.ndarray
    schedule_times: np.ndarray
    schedule_u1: np.ndarray
    schedule_u2: np.ndarray
    nash_gap_bound: np.ndarray | None = None
    certificate: np.ndarray | None = None
    points: dict[str, np.ndarray] = field(default_factory=dict)
    alternatives: dict[str, np.ndarray] = field(default_factory=dict)
    path: str | None = None

    def __post_init__(self) -> None:
        n = int(self.x1_0.shape[0])
        if self.nash_gap_bound is None:
            self.nash_gap_bound = np.full(n, np.nan)
        if self.certificate is None:
            self.certificate = np.where(self.done, UNAUDITED, "").astype(object)

    @property
    def n(self) -> int:
        return int(self.x1_0.shape[0])

    @property
    def game(self) -> SwarmGame:
        return SwarmGame.from_toml_string(self.meta["game_toml"], source="<dataset game>")

    @property
    def complete(self) -> bool:
        return bool(np.all(self.done))

    def schedule(self, i: int) -> OpenLoopSchedule | None:
        """Sample ``i``'s exact open-loop equilibrium schedule (``None`` if it has none)."""
        a, b = int(self.schedule_offsets[i]), int(self.schedule_offsets[i + 1])
        if b - a < 2:
            return None
        k = self.schedule_u_offsets
        return OpenLoopSchedule(times=self.schedule_times[a:b],
                                u1=self.schedule_u1[k[i]:k[i + 1]],
                                u2=self.schedule_u2[k[i]:k[i + 1]])

    @property
    def n_alternatives(self) -> int:
        """Number of stored non-selected certified pure equilibria (all samples)."""
        s = self.alternatives.get("sample")
        return 0 if s is None else int(s.size)

    def alternatives_of(self, i: int) -> np.ndarray:
        """Rows of :attr:`alternatives` that belong to sample ``i`` (possibly none)."""
        s = self.alternatives.get("sample")
        return np.zeros(0, np.int64) if s is None else np.flatnonzero(s == int(i))

    def alternative_schedule(self, j: int) -> OpenLoopSchedule:
        """The exact schedule of alternative equilibrium row ``j``."""
        a = self.alternatives
        o, k = a["schedule_offsets"], a["schedule_u_offsets"]
        return OpenLoopSchedule(times=a["schedule_times"][o[j]:o[j + 1]],
                                u1=a["schedule_u1"][k[j]:k[j + 1]],
                                u2=a["schedule_u2"][k[j]:k[j + 1]])

    def differences(self, other: GroundTruthDataset, *,
                    ignore: tuple[str, ...] = TIMING_FIELDS) -> list[str]:
        """Names of the fields that differ from ``other`` (timings ignored by default).

        Two runs with the same parameters and seed give no differences,
        whatever the number of workers or interruptions.
        """
        diffs = [k for k in ("game_toml", "sampler", "seed", "n", "grid_intervals", "options")
                 if self.meta.get(k) != other.meta.get(k)]
        for name in self.__dataclass_fields__:
            if name in ("meta", "points", "alternatives", "path") or name in ignore:
                continue
            a, b = getattr(self, name), getattr(other, name)
            if a.shape != b.shape or not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                diffs.append(name)
        for group in ("points", "alternatives"):
            mine, theirs = getattr(self, group), getattr(other, group)
            for k in sorted(set(mine) | set(theirs)):
                a, b = mine.get(k), theirs.get(k)
                if a is None or b is None or a.shape != b.shape or not np.array_equal(
                        a, b, equal_nan=a.dtype.kind == "f"):
                    diffs.append(f"{group}/{k}")
        return diffs

    def summary(self) -> dict[str, Any]:
        """Counts and means over the finished samples (the ``--json`` summary's core)."""
        done = self.done
        cert = done & self.certified
        failed: dict[str, int] = {}
        for s in self.status[done & ~self.certified]:
            name = Status(int(s)).name.lower()
            failed[name] = failed.get(name, 0) + 1
        certificates: dict[str, int] = {}
        for c in self.certificate[cert]:
            certificates[str(c)] = certificates.get(str(c), 0) + 1
        times = self.solve_time_s[done]
        return {
            "n": int(self.n),
            "done": int(done.sum()),
            "not_solved": int(self.n - done.sum()),
            "complete": bool(done.all()),
            "format_version": int(self.meta.get("format_version", 1)),
            "succeeded": int((done & self.success).sum()),
            "certified": int(cert.sum()),
            "failed_by_status": failed,
            "mean_payoffs": (self.payoffs[cert].mean(0).tolist() if cert.any()
                             else [float("nan")] * 2),
            "median_solve_s": float(np.median(times)) if times.size else float("nan"),
            "alternatives": self.n_alternatives,
            "samples_with_alternatives": int(np.unique(self.alternatives.get(
                "sample", np.zeros(0, np.int64))).size),
            "certificates": certificates,
        }


def _points_table(d: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Flat supervised-PINN table: every grid point of every certified pure sample."""
    keep = np.flatnonzero(d["done"] & d["certified"] & (d["equilibrium"] == "pure"))
    G1 = d["t"].size
    M = d["x1_0"].shape[1]
    if keep.size == 0:
        return {"sample": np.zeros(0, np.int64), "t": np.zeros(0), "tau": np.zeros(0),
                "x1": np.zeros((0, M)), "x2": np.zeros((0, M)), "V1": np.zeros(0),
                "V2": np.zeros(0), "lam1": np.zeros((0, M)), "lam2": np.zeros((0, M))}
    T = float(d["t"][-1])
    return {
        "sample": np.repeat(keep, G1),
        "t": np.tile(d["t"], keep.size),
        "tau": T - np.tile(d["t"], keep.size),
        "x1": d["x1"][keep].reshape(-1, M), "x2": d["x2"][keep].reshape(-1, M),
        # No running payoff: the open-loop value along the equilibrium is its terminal payoff.
        "V1": np.repeat(d["payoffs"][keep, 0], G1), "V2": np.repeat(d["payoffs"][keep, 1], G1),
        "lam1": d["lam1"][keep].reshape(-1, M), "lam2": d["lam2"][keep].reshape(-1, M),
    }


def write_dataset(path: str | Path, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Write the whole dataset to ``path`` atomically (temporary file + rename)."""
    str_dt = h5py.string_dtype()
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            for k, v in meta.items():
                f.attrs[k] = json.dumps(v) if isinstance(v, dict | list) else v
            f.attrs["status_names"] = json.dumps({int(s): s.name for s in Status})
            f.attrs["complete"] = bool(np.all(arrays["done"]))
            s = f.create_group("samples")
            for k in ("x1_0", "x2_0", "done", "status", "success", "certified", "payoffs",
                      "nash_gap", "solve_time_s"):
                s.create_dataset(k, data=arrays[k])
            s.create_dataset("message", data=arrays["message"].astype(object), dtype=str_dt)
            s.create_dataset("equilibrium", data=arrays["equilibrium"].astype(object),
                             dtype=str_dt)
            s.create_dataset("nash_gap_bound", data=arrays["nash_gap_bound"])
            s.create_dataset("certificate", data=arrays["certificate"].astype(object),
                             dtype=str_dt)
            tr = f.create_group("trajectories")
            tr.create_dataset("t", data=arrays["t"])
            for k in ("x1", "x2", "lam1", "lam2", "u1", "u2"):
                tr.create_dataset(k, data=arrays[k], compression="gzip", compression_opts=1,
                                  shuffle=True)
            sc = f.create_group("schedules")
            for k in ("offsets", "u_offsets", "times", "u1", "u2"):
                sc.create_dataset(k, data=arrays[f"schedule_{k}"])
            alt = f.create_group("alternatives")
            for k in ("sample", *ALTERNATIVE_FIELDS, "schedule_offsets", "schedule_u_offsets",
                      "schedule_times", "schedule_u1", "schedule_u2"):
                v = arrays[f"alt_{k}"]
                if v.ndim == 3 and v.shape[0]:
                    alt.create_dataset(k, data=v, compression="gzip", compression_opts=1,
                                       shuffle=True)
                else:
                    alt.create_dataset(k, data=v)
            pts = f.create_group("points")
            for k, v in _points_table(arrays).items():
                pts.create_dataset(k, data=v, compression="gzip", compression_opts=1,
                                   shuffle=True)


def read_meta(path: str | Path) -> dict[str, Any]:
    """The file's metadata attributes; ValueError if it is not a readable swarmocp dataset."""
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            attrs = dict(f.attrs)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{str(path)!r} is not a readable HDF5 file: {exc}") from None
    if attrs.get("format") != FORMAT_NAME:
        raise ValueError(f"{str(path)!r} is not a swarmocp ground-truth dataset "
                         f"(attribute format={attrs.get('format')!r})")
    out: dict[str, Any] = {}
    for k, v in attrs.items():
        if isinstance(v, bytes):
            v = v.decode()
        if isinstance(v, np.generic):
            v = v.item()
        if k in ("options", "status_names") and isinstance(v, str):
            v = json.loads(v)
        out[k] = v
    return out


def load_dataset(path: str | Path) -> GroundTruthDataset:
    """Load a dataset file into typed arrays (see :class:`GroundTruthDataset`)."""
    meta = read_meta(path)
    try:
        return _load(path, meta)
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise ValueError(f"{str(path)!r} is a damaged swarmocp dataset (cannot read it: "
                         f"{exc})") from None


def _load(path: str | Path, meta: dict[str, Any]) -> GroundTruthDataset:
    with h5py.File(path, "r") as f:
        s, tr, sc = f["samples"], f["trajectories"], f["schedules"]
        data = {k: s[k][()] for k in ("x1_0", "x2_0", "done", "status", "success", "certified",
                                      "payoffs", "nash_gap", "solve_time_s")}
        data["message"] = np.array(s["message"].asstr()[()], dtype=object)
        data["equilibrium"] = np.array(s["equilibrium"].asstr()[()], dtype=object)
        if "certificate" in s:
            data["certificate"] = np.array(s["certificate"].asstr()[()], dtype=object)
            data["nash_gap_bound"] = s["nash_gap_bound"][()]
        data.update({k: tr[k][()] for k in ("t", "x1", "x2", "lam1", "lam2", "u1", "u2")})
        data.update({f"schedule_{k}": sc[k][()]
                     for k in ("offsets", "u_offsets", "times", "u1", "u2")})
        points = {k: v[()] for k, v in f["points"].items()}
        alternatives = ({k: v[()] for k, v in f["alternatives"].items()}
                        if "alternatives" in f else _no_alternatives(data))
    return GroundTruthDataset(meta=meta, points=points, alternatives=alternatives,
                              path=str(path), **data)


def _no_alternatives(data: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The empty ``alternatives`` group of a version-1 file."""
    G1, M, E = data["x1"].shape[1], data["x1"].shape[2], data["u1"].shape[2]
    out = {"sample": np.zeros(0, np.int64), "payoffs": np.zeros((0, 2)),
           "nash_gap": np.zeros(0), "schedule_offsets": np.zeros(1, np.int64),
           "schedule_u_offsets": np.zeros(1, np.int64), "schedule_times": np.zeros(0),
           "schedule_u1": np.zeros((0, E)), "schedule_u2": np.zeros((0, E))}
    for k, w in (("x1", M), ("x2", M), ("lam1", M), ("lam2", M), ("u1", E), ("u2", E)):
        out[k] = np.zeros((0, G1, w))
    return out
