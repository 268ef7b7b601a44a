"""The Python blocks of README.md and docs/*.md run as written.

Every fenced block opened with ```` ```python ```` in ``README.md`` and in each
``docs/*.md`` (new pages are picked up automatically) is executed. The blocks
of one file run in order in one namespace, so a block may use the names and
files of the blocks before it; each file runs in a fresh temporary working
directory, with matplotlib's headless ``Agg`` backend and torch held to one
thread.

Words after ``python`` on the opening fence line mark a block:

- ```` ```python no-run ````: deliberately not runnable (a fragment, a
  placeholder path, hours of work); shown, never executed. Use it sparingly
  and say in the text why the block does not run.
- ```` ```python slow ````: runs only with ``-m slow``; the whole file's test
  is then marked ``slow`` (later blocks may depend on it). Keep the default
  run of all files under about a minute.

Other fences (```` ```bash ````, ```` ```toml ````, indented text) are not run.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MARKS = {"no-run", "slow"}
_FENCE = re.compile(r"^(\s*)```(.*)$")


@dataclass(frozen=True)
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    code: str
    marks: frozenset[str]


def doc_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def python_blocks(path: Path) -> list[Block]:
    """The ```` ```python ```` blocks of one Markdown file, in order."""
    blocks: list[Block] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, info = m.group(1), m.group(2).strip()
        words = info.split()
        start = i
        i += 1
        body: list[str] = []
        while i < len(lines) and not lines[i].strip().startswith("```"):
            body.append(lines[i][len(indent):] if lines[i].startswith(indent) else lines[i])
            i += 1
        i += 1  # the closing fence
        if words and words[0] == "python":
            unknown = set(words[1:]) - MARKS
            if unknown:
                raise ValueError(f"{path.relative_to(ROOT)}:{start + 1}: unknown block mark(s) "
                                 f"{sorted(unknown)}; expected some of {sorted(MARKS)}")
            blocks.append(Block(path, start + 1, "\n".join(body) + "\n", frozenset(words[1:])))
    return blocks


def _params():
    params = []
    for path in doc_files():
        blocks = python_blocks(path)
        if not any("no-run" not in b.marks for b in blocks):
            continue
        marks = [pytest.mark.slow] if any("slow" in b.marks for b in blocks) else []
        params.append(pytest.param(path, id=str(path.relative_to(ROOT)), marks=marks))
    return params


def test_the_docs_have_python_blocks():
    assert python_blocks(ROOT / "README.md"), "README.md has no ```python block"
    assert sum(len(python_blocks(p)) for p in doc_files()) >= 5


@pytest.mark.parametrize("path", _params())
def test_python_blocks_run(path, tmp_path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.chdir(tmp_path)
    try:
        import matplotlib

        matplotlib.use("Agg", force=True)
    except ImportError:
        pass
    blocks = [b for b in python_blocks(path) if "no-run" not in b.marks]
    if any(re.search(r"\b(torch|pinn|nashq)\b", b.code) for b in blocks):
        torch = pytest.importorskip("torch")
        torch.set_num_threads(1)
    namespace: dict = {"__name__": "__docs__"}
    for block in blocks:
        where = f"{path.relative_to(ROOT)}:{block.line}"
        # blank lines first, so that tracebacks give the line numbers of the .md file
        code = compile("\n" * block.line + block.code, str(path.relative_to(ROOT)), "exec")
        try:
            exec(code, namespace)
        except Exception as exc:  # name the block, keep the traceback
            raise AssertionError(f"the ```python block at {where} failed: "
                                 f"{type(exc).__name__}: {exc}") from exc
    try:
        import matplotlib.pyplot as plt

        plt.close("all")
    except ImportError:
        pass
    assert os.getcwd() == str(tmp_path)


# ------------------------------------------------------------ benchmark results
def _index_rows() -> dict[str, str]:
    """``{file name: meta column}`` of benchmarks/results/INDEX.md."""
    rows = {}
    for line in (ROOT / "benchmarks" / "results" / "INDEX.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 6 and cells[0].startswith("`") and cells[0].endswith("`"):
            rows[cells[0].strip("`")] = cells[4]
    return rows


def _tracked_results() -> list[str]:
    import subprocess

    proc = subprocess.run(["git", "-C", str(ROOT), "ls-files", "benchmarks/results"],
                          capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        pytest.skip("not a git checkout")
    return [Path(p).name for p in proc.stdout.split() if Path(p).name != "INDEX.md"]


def test_results_index_lists_every_result_file():
    rows = _index_rows()
    missing = sorted(set(_tracked_results()) - set(rows))
    assert not missing, f"benchmarks/results/INDEX.md has no row for: {missing}"


def test_new_result_files_carry_meta():
    import json

    rows = _index_rows()
    bad = []
    for name in _tracked_results():
        path = ROOT / "benchmarks" / "results" / name
        if path.suffix != ".json" or not path.is_file():
            continue
        data = json.loads(path.read_text(encoding="utf-8"))
        has_meta = isinstance(data, dict) and isinstance(data.get("meta"), dict)
        if not has_meta and rows.get(name) != "no":
            bad.append(name)
        if has_meta and not {"commit", "host", "utc", "argv"} <= set(data["meta"]):
            bad.append(f"{name} (incomplete meta)")
    assert not bad, ("result files without the \"meta\" record of benchmarks/_meta.py "
                     f"(only the legacy rows marked `no` in INDEX.md may lack it): {bad}")
