"""The torch plumbing shared by :mod:`pinn` and :mod:`nashq`: devices, dtypes, files, threads.

This module imports torch; only the torch-based packages import it (``import
swarmocp`` never does).

* :func:`resolve_device` / :func:`resolve_dtype` turn config strings into torch
  objects, with a one-line ``ValueError`` for anything else (CUDA asked for
  where there is none included).
* :func:`safe_load` reads a file with ``torch.load(..., weights_only=True)``,
  which refuses any pickle that would construct arbitrary objects or run code;
  such a file (and a truncated or foreign one) is a ``ValueError`` naming it.
* :func:`atomic_save` writes ``torch.save`` archives through
  :mod:`swarmocp._io`: the file appears whole or not at all.
* :func:`blockwise` evaluates a batched function in blocks of one fixed shape,
  so that a row's result does not depend on the other rows of its batch.
* :func:`resolve_threads`, :func:`apply_threads` and :func:`use_threads` choose
  torch's intra-op thread count deliberately (:func:`auto_threads`); the
  command-line side (``--threads``) is ``swarmocp.cli.train_pinn.parse_threads``.
"""

from __future__ import annotations

import os
import pickle
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

# MKL's conditional numerical reproducibility, set before torch's MKL first runs: without
# a CNR branch, MKL's default dispatch on some processors (seen on an AMD EPYC with
# AVX-512) computes a matrix-product row differently by its position in the block, so a
# state's PINN gradient differed in the last bits by which batch it was in (breaking
# `blockwise`'s contract); "AUTO" keeps the processor's fastest branch, deterministically.
# A value the user set is kept.
os.environ.setdefault("MKL_CBWR", "AUTO")

import torch

from ._io import atomic_write_with
from ._workers import available_cores

__all__ = [
    "BLOCK_ROWS",
    "apply_threads",
    "atomic_save",
    "auto_threads",
    "available_cores",
    "blockwise",
    "resolve_device",
    "resolve_dtype",
    "resolve_threads",
    "safe_load",
    "use_threads",
]

DTYPES = {"float32": torch.float32, "float64": torch.float64}


# ----------------------------------------------------------------------------- devices
def resolve_device(device: str | torch.device | None) -> torch.device:
    """The torch device named by ``device``.

    Parameters
    ----------
    device : str, torch.device or None
        ``"auto"`` or ``None``: CUDA when available, else the CPU; otherwise
        ``"cpu"``, ``"cuda"``, ``"cuda:N"`` or any name torch accepts.

    Raises
    ------
    ValueError
        For a name torch does not know, or a CUDA device where CUDA is not available.
    """
    if device is None or str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise ValueError(f"`device` must be auto, cpu, cuda or cuda:N; got {device!r}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"`device` {device!r} requested but CUDA is not available here")
    return dev


def resolve_dtype(dtype: str | torch.dtype) -> torch.dtype:
    """``"float32"``/``"float64"`` (or those torch dtypes) -> the torch dtype.

    Raises
    ------
    ValueError
        For any other value.
    """
    if isinstance(dtype, torch.dtype) and dtype in DTYPES.values():
        return dtype
    if isinstance(dtype, str) and dtype in DTYPES:
        return DTYPES[dtype]
    raise ValueError(f"`dtype` must be 'float32' or 'float64'; got {dtype!r}")


# ----------------------------------------------------------------------------- files
def safe_load(path: str | Path, map_location: Any = "cpu") -> Any:
    """``torch.load(path, map_location, weights_only=True)`` with one-line errors.

    Parameters
    ----------
    path : str or Path
    map_location : optional
        As for :func:`torch.load`.

    Raises
    ------
    ValueError
        If the file does not exist, cannot be read as a torch archive, or holds
        anything but tensors and plain data (e.g. a pickle that would run code:
        it is refused, never executed). The message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"file {str(path)!r} does not exist")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # pickle-protocol notices
            return torch.load(path, map_location=map_location, weights_only=True)
    except (pickle.UnpicklingError, AttributeError) as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        why = next((ln for ln in lines if "Unsupported" in ln), lines[0] if lines else
                   type(exc).__name__).rstrip(".")
        raise ValueError(f"refusing to load {str(path)!r}: it is not a plain tensor file "
                         f"(torch.load with weights_only=True rejected it: {why}); swarmocp "
                         f"files hold only tensors and plain data, and pickles that would run "
                         f"code are never loaded") from None
    except (RuntimeError, EOFError, OSError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"cannot read {str(path)!r} as a torch file: {first}") from None


def atomic_save(obj: Any, path: str | Path) -> Path:
    """``torch.save(obj, path)`` atomically (:mod:`swarmocp._io`); return ``path``."""
    return atomic_write_with(path, lambda tmp: torch.save(obj, tmp))


# ----------------------------------------------------------------------------- threads
def auto_threads(cores: int | None = None) -> int:
    """The ``"auto"`` thread count for ``cores`` usable cores (default: this machine's).

    ``$OMP_NUM_THREADS``, when set to a positive integer, wins (the user chose).
    Otherwise 1 on machines with at most 4 cores, where a second busy process
    makes torch's default of one thread per core oversubscribe the CPU (50
    PINN steps took 9.3 s instead of 0.16 s with 2 threads on 2 busy cores,
    issue 18), and ``min(cores // 2, 8)`` beyond: the networks are small, so more
    intra-op threads gain little, and half the cores stay free for others.
    """
    env = os.environ.get("OMP_NUM_THREADS", "").strip()
    if env.isdigit() and int(env) > 0:
        return int(env)
    n = available_cores() if cores is None else int(cores)
    return 1 if n <= 4 else min(n // 2, 8)


def resolve_threads(value: int | str | None) -> int:
    """The intra-op thread count for a ``threads`` setting.

    Parameters
    ----------
    value : int, "auto" or None
        A positive integer is used as given; ``"auto"`` or ``None`` follows
        :func:`auto_threads`.

    Raises
    ------
    ValueError
        For anything else.
    """
    if value is None or value == "auto":
        return auto_threads()
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"`threads` must be a positive integer or 'auto'; got {value!r}")
    return value


def apply_threads(value: int | str | None) -> int:
    """``torch.set_num_threads(resolve_threads(value))``; return the previous count."""
    n = resolve_threads(value)
    previous = torch.get_num_threads()
    if n != previous:
        torch.set_num_threads(n)
    return previous


@contextmanager
def use_threads(value: int | str | None) -> Iterator[int]:
    """Run the block with ``resolve_threads(value)`` intra-op threads, then restore the count."""
    previous = apply_threads(value)
    try:
        yield torch.get_num_threads()
    finally:
        if torch.get_num_threads() != previous:
            torch.set_num_threads(previous)


# ----------------------------------------------------------------------------- batches
#: Rows of every block that :func:`blockwise` evaluates.
BLOCK_ROWS = 256


def blockwise(fn: Any, *inputs: torch.Tensor, rows: int = BLOCK_ROWS) -> Any:
    """``fn(*inputs)`` evaluated on blocks of exactly ``rows`` rows, concatenated.

    Torch's matrix products and vectorized kernels choose their code path by
    shape, so the same row evaluated in batches of different sizes differs in
    the last bits (an ad-hoc check: 6e-8 in a float32 Q-network, 2.5e-7 in a PINN
    gradient, 1e-9 in a closed-loop payoff). A feedback law that is discontinuous
    in its input (bang-bang, an argmax over actions) can turn such a difference
    into a different control on rare states, so a simulated payoff would depend on
    which other states were simulated with it. Every block here has the shape
    ``(rows, ...)`` (the last one padded by repeating its last row): a row's result
    depends on that row alone (``tests/test_torch_helpers.py`` checks it bitwise).

    Parameters
    ----------
    fn : callable
        Row-wise batched function of tensors ``(N, ...)``; returns a tensor or a
        (named) tuple of tensors with leading dimension ``N``.
    inputs : Tensor
        Same leading dimension ``N``.
    rows : int
        Block size.
    """
    n = inputs[0].shape[0]
    parts = []
    for start in range(0, max(n, 1), rows):
        block = [x[start:start + rows] for x in inputs]
        k = block[0].shape[0]
        if k < rows:
            block = [torch.cat([b, b[-1:].expand(rows - k, *b.shape[1:])]) if k else
                     torch.zeros((rows, *b.shape[1:]), dtype=b.dtype, device=b.device)
                     for b in block]
        out = fn(*block)
        parts.append(out[:k] if isinstance(out, torch.Tensor) else
                     _like(out, [o[:k] for o in out]))
    if isinstance(parts[0], torch.Tensor):
        return torch.cat(parts)
    return _like(parts[0], [torch.cat(col) for col in zip(*parts, strict=True)])


def _like(proto: Any, items: list[torch.Tensor]) -> Any:
    """``items`` as the tuple type of ``proto`` (a plain or a named tuple)."""
    return type(proto)(*items) if hasattr(proto, "_fields") else tuple(items)
