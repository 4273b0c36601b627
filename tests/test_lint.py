"""Lint and types: ruff's configured rule set over the whole project, mypy over the core and the
method/solver contract (``pyproject.toml`` holds both configurations), and every suppression comment
with its reason."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from helpers import ROOT


def _tool(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_ruff_finds_nothing():
    res = _tool("ruff", "check", "--no-cache", ".")
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]


@pytest.mark.cli
def test_mypy_finds_nothing(tmp_path):
    res = _tool("mypy", "--cache-dir", str(tmp_path / "mypy"))
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]


def test_every_noqa_says_why():
    """A suppression comment is ``noqa: CODE - why``: a decision, with its reason beside it."""
    bare = []
    for pkg in ("methods", "plants", "pipeline", "hydra_plugins", "tests"):
        for path in (ROOT / pkg).rglob("*.py"):
            if path.name == "test_lint.py":  # (its own patterns)
                continue
            for i, line in enumerate(path.read_text().splitlines(), 1):
                if re.search(r"#\s*noqa\b", line) and not re.search(r"# noqa: [A-Z]+\d+(, [A-Z]+\d+)* - \S", line):
                    bare.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not bare, bare
