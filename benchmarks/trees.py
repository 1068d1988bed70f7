"""Source trees to measure side by side: this checkout and a baseline commit (benchmarks.run).

A baseline is checked out into a temporary detached git worktree and run by the same
interpreter and venv with its own source first on the import path (``PYTHONPATH``): the
editable install's path entry comes after it, and every process started here checks that
``torsim.__file__`` lies in the tree it is meant to measure. Both trees are run the same way,
so that neither gets an advantage from being imported differently.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
CURRENT_ROOT = HERE.parent


@dataclass(frozen=True)
class Tree:
    """A source tree of torsim: ``label`` for the tables, ``root`` holds the package."""

    label: str
    root: Path
    commit: str

    def env(self) -> dict:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(self.root), env.get("PYTHONPATH", "")]).rstrip(
            os.pathsep
        )
        return env

    def check_import(self) -> str:
        """``torsim.__file__`` as this tree's processes see it; exits if it is not this tree's."""
        out = subprocess.run(
            [sys.executable, "-c", "import torsim; print(torsim.__file__)"],
            env=self.env(),
            cwd=self.root,
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
        _check_inside(out, self)
        return out


def _check_inside(path: str, tree: Tree) -> None:
    if not Path(path).resolve().is_relative_to(tree.root.resolve()):
        raise SystemExit(f"{tree.label}: imported torsim from {path}, not from {tree.root}")


def _git(*args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(CURRENT_ROOT), *args], check=True, capture_output=True, text=True
    ).stdout.strip()


def current_tree() -> Tree:
    commit = _git("rev-parse", "--short", "HEAD")
    dirty = " (with uncommitted changes)" if _git("status", "--porcelain", "--", "torsim") else ""
    return Tree(f"current {commit}{dirty}", CURRENT_ROOT, commit)


@contextlib.contextmanager
def baseline_tree(commit: str) -> Iterator[Tree]:
    """``commit`` checked out into a temporary detached worktree, removed afterwards."""
    try:
        sha = _git("rev-parse", "--verify", "--short", f"{commit}^{{commit}}")
    except subprocess.CalledProcessError:
        raise SystemExit(f"--baseline: no commit '{commit}' in {CURRENT_ROOT}") from None
    folder = Path(tempfile.mkdtemp(prefix="torsim-baseline-"))
    root = folder / "tree"
    _git("worktree", "add", "--detach", "--quiet", str(root), sha)
    try:
        yield Tree(f"baseline {sha}", root, sha)
    finally:
        try:
            _git("worktree", "remove", "--force", str(root))
        except subprocess.CalledProcessError as exc:  # never prune: other worktrees share .git
            print(f"could not remove the worktree {root}: {exc.stderr.strip()}", file=sys.stderr)
        shutil.rmtree(folder, ignore_errors=True)


class AccelerationRunner:
    """A process of ``tree`` that times the 20 s acceleration run on request (b1_driver.py):
    one process per tree, kept alive, so that runs of two trees can be interleaved and
    neither pays its imports or its first-run costs inside the timing."""

    def __init__(self, tree: Tree):
        self.tree = tree
        self.proc = subprocess.Popen(
            [sys.executable, str(HERE / "b1_driver.py")],
            env=tree.env(),
            cwd=tree.root,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        self.torsim_file = self._read()["torsim_file"]
        _check_inside(self.torsim_file, tree)

    def _read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"{self.tree.label}: the acceleration runner ended")
        return json.loads(line)

    def run(self) -> dict:
        """One timed run: {"wall_s", "speed_end_kmh", ...}."""
        self.proc.stdin.write("run\n")
        self.proc.stdin.flush()
        return self._read()

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.proc.stdin.close()
        self.proc.wait(timeout=60)
