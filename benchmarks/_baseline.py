"""A git revision of the package as a benchmark's baseline, timed in the same run.

``bench_scaling.py`` and ``bench_ground_truth.py`` time an older revision
(``--baseline REV``) on the same states as this code, in the same run, so that
both see the same machine and the same load. How:

- :class:`Baseline` checks out ``REV`` into a temporary ``git worktree``
  (detached; removed again on exit, also on Ctrl-C or SIGTERM where the caller
  turns SIGTERM into an exception) and gives the environment that makes a
  subprocess import *its* ``swarmocp`` (``PYTHONPATH`` = the worktree; it comes
  before the editable install's finder, and :meth:`Baseline.check_imported`
  verifies it from the ``swarmocp.__file__`` the subprocess reports);
- the subprocess runs the *calling script* (today's file, so that both sides
  share the timing and record code) in a worker mode, written against the API
  both revisions share. ``bench_scaling.py`` starts one per graph and reads its
  JSONL file; ``bench_ground_truth.py`` keeps one :class:`Worker` for the whole
  run and sends it one request per solve (:func:`serve` is the worker's side),
  so that it can interleave the two revisions state by state;
- :func:`compare_records` compares the two revisions' records of the same
  states: the ratio of median times and whether the answers agree.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import traceback
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

__all__ = ["DEFAULT_BASELINE", "PAYOFF_TOL", "REPO", "Baseline", "Worker", "compare_records",
           "resolve", "serve"]

REPO = Path(__file__).resolve().parents[1]
#: The revision both benchmarks compare with by default: the solver before its compiled kernels.
DEFAULT_BASELINE = "037ed66"
#: Certified payoffs of the two revisions further apart than this count as different equilibria.
PAYOFF_TOL = 1e-6


def resolve(rev: str) -> str:
    """The full commit of ``rev`` in this repository; ValueError if it is none."""
    proc = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify", "--quiet",
                           f"{rev}^{{commit}}"], capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise ValueError(f"--baseline {rev!r} is not a commit of {REPO}")
    return proc.stdout.strip()


class Baseline:
    """A temporary ``git worktree`` at ``rev`` whose package a subprocess imports."""

    def __init__(self, rev: str):
        self.rev, self.commit = rev, resolve(rev)
        self.path: Path | None = None

    def __enter__(self) -> Baseline:
        self.path = Path(tempfile.mkdtemp(prefix=f"swarmocp-baseline-{self.commit[:7]}-"))
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "--quiet",
                        str(self.path), self.commit], check=True, capture_output=True)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.path is not None:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force",
                            str(self.path)], check=False, capture_output=True)
            shutil.rmtree(self.path, ignore_errors=True)
            subprocess.run(["git", "-C", str(REPO), "worktree", "prune"], check=False,
                           capture_output=True)

    def env(self) -> dict[str, str]:
        """This process's environment with the worktree as ``PYTHONPATH``."""
        assert self.path is not None, "use the Baseline as a context manager"
        return {**os.environ, "PYTHONPATH": str(self.path / "")}

    def check_imported(self, files: Iterable[str]) -> None:
        """RuntimeError unless every ``swarmocp.__file__`` reported lies in the worktree."""
        files = set(files)
        if files and not all(str(self.path) in f for f in files):
            raise RuntimeError(f"the baseline subprocess imported swarmocp from {sorted(files)}, "
                               f"not from the worktree {self.path}")

    def worker(self, script: str | Path, *args: str) -> Worker:
        """A :class:`Worker` running ``python script *args`` at this revision."""
        assert self.path is not None, "use the Baseline as a context manager"
        return Worker([sys.executable, str(Path(script).resolve()), *args], env=self.env(),
                      cwd=self.path)


class Worker:
    """A persistent subprocess that answers one JSON request per line (see :func:`serve`).

    ``request(obj)`` sends ``obj`` and returns the reply; an ``{"error": ...}`` reply or
    a dead subprocess raises RuntimeError. Leaving the context (or :meth:`close`) ends the
    subprocess: its stdin is closed, and it is killed if it has not exited 10 s later.
    """

    def __init__(self, cmd: Sequence[str], env: Mapping[str, str], cwd: str | Path):
        self.proc = subprocess.Popen(list(cmd), env=dict(env), cwd=cwd, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, bufsize=1)

    def request(self, obj: dict[str, Any]) -> dict[str, Any]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        try:
            self.proc.stdin.write(json.dumps(obj) + "\n")
            self.proc.stdin.flush()
        except BrokenPipeError:
            pass  # reported below from the missing reply
        line = self.proc.stdout.readline()
        if not line:
            rc = self.proc.wait()
            raise RuntimeError(f"the baseline worker exited (code {rc}) without answering")
        reply = json.loads(line)
        if "error" in reply:
            raise RuntimeError(f"the baseline worker failed:\n{reply['error']}")
        return reply

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                if self.proc.stdin is not None:
                    self.proc.stdin.close()
                self.proc.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()

    def __enter__(self) -> Worker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def serve(handle: Callable[[dict[str, Any]], dict[str, Any]], stdin: TextIO | None = None
          ) -> int:
    """The worker's side of :class:`Worker`: ``handle`` each JSON line of stdin, reply with
    one JSON line, until stdin closes. File descriptor 1 is moved to stderr first, so that
    whatever the solvers print (CasADi and IPOPT write to fd 1) cannot corrupt the replies;
    an exception of ``handle`` becomes an ``{"error": traceback}`` reply, and Ctrl-C ends
    the worker quietly (the parent, which gets it too, reports it)."""
    sys.stdout.flush()
    out = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    src = stdin or sys.stdin
    try:
        for line in iter(src.readline, ""):
            if not line.strip():
                continue
            try:
                reply = handle(json.loads(line))
            except Exception:
                reply = {"error": traceback.format_exc()}
            out.write(json.dumps(reply, default=float) + "\n")
            out.flush()
    except KeyboardInterrupt:  # Ctrl-C reaches the whole process group: the parent reports it
        return 130
    return 0


def compare_records(new: Mapping[Any, Mapping[str, Any]], base: Mapping[Any, Mapping[str, Any]],
                    time_key: str) -> dict[str, Any]:
    """The two revisions on the states both have records of (``{state: record}`` each).

    ``ratio``: the baseline's median ``time_key`` over this code's, on those states;
    ``max_payoff_diff`` / ``n_payoffs_differ`` (above :data:`PAYOFF_TOL`): the payoffs
    where both certified (a different certified equilibrium shows up as a large
    difference); ``same_status`` / ``same_equilibrium_kind`` / ``same_certificate``:
    how many of the common states agree on each; ``new`` / ``baseline``: their counts of
    statuses, equilibrium kinds and (certified) certificate kinds on the common states.
    """
    common = sorted(set(new) & set(base))
    both = [i for i in common if new[i]["success"] and base[i]["success"]]
    diffs = [float(np.max(np.abs(np.subtract(new[i]["payoffs"], base[i]["payoffs"]))))
             for i in both]
    ratio = None
    if common:
        ratio = (float(np.median([base[i][time_key] for i in common]))
                 / float(np.median([new[i][time_key] for i in common])))

    def counts(recs: Mapping[Any, Mapping[str, Any]]) -> dict[str, Any]:
        sel = [recs[i] for i in common]
        return {"statuses": dict(Counter(r["status"] for r in sel)),
                "equilibria": dict(Counter(str(r["equilibrium"]) for r in sel)),
                "certificates": dict(Counter(str(r.get("certificate")) for r in sel
                                             if r["success"]))}

    def same(key: str) -> int:
        return sum(new[i].get(key) == base[i].get(key) for i in common)

    return {"n_common": len(common), "ratio": ratio, "n_both_certified": len(both),
            "max_payoff_diff": max(diffs) if diffs else None,
            "n_payoffs_differ": sum(d > PAYOFF_TOL for d in diffs),
            "same_status": same("status"), "same_equilibrium_kind": same("equilibrium"),
            "same_certificate": same("certificate"),
            "new": counts(new), "baseline": counts(base)}
