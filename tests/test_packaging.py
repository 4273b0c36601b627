"""The installable package: a wheel built from the project's files holds every module and every
config, and, installed (not editable) into a fresh virtual environment, runs the main command
from an empty folder."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import yaml

from helpers import ROOT

#: What the wheel is built from: the project's own files (as a clean clone has them).
SOURCES = ("pyproject.toml", "README.md", "conf", "methods", "pipeline", "plants", "hydra_plugins")


def _project_files() -> list[Path]:
    """The files of a clean checkout (git's tracked and new, not ignored, files; else the source folders)."""
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "ls-files", "--cached", "--others", "--exclude-standard"],
                             capture_output=True, text=True, check=True).stdout.split()
        files = [ROOT / f for f in out if f.split("/")[0] in SOURCES and (ROOT / f).is_file()]
    except (OSError, subprocess.CalledProcessError):
        files = [p for s in SOURCES for p in ([ROOT / s] if (ROOT / s).is_file() else (ROOT / s).rglob("*"))
                 if p.is_file() and "__pycache__" not in p.parts]
    return files


def _run(cmd: list[str], cwd: Path, env: dict | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env, timeout=timeout)
    assert res.returncode == 0, (" ".join(map(str, cmd)), res.stdout[-2000:], res.stderr[-3000:])
    return res


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel ``pip wheel`` builds from a copy of the project's files."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    for path in _project_files():
        dest = src / path.relative_to(ROOT)
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, dest)
    _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(tmp / "dist"), str(src)], cwd=tmp)
    (built,) = (tmp / "dist").glob("ddtune-*.whl")
    return built


@pytest.mark.cli
def test_the_wheel_holds_every_module_and_config(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    configs = sorted(p.relative_to(ROOT / "conf").as_posix() for p in (ROOT / "conf").rglob("*.yaml"))
    missing = [c for c in configs if f"pipeline/conf/{c}" not in names]
    assert configs and not missing, missing
    modules = [p.relative_to(ROOT).as_posix() for pkg in ("methods", "plants", "pipeline", "hydra_plugins")
               for p in (ROOT / pkg).rglob("*.py")]
    assert not [m for m in modules if m not in names]
    assert "methods/optim/pyswarms_logging.yaml" in names
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    scripts = zipfile.ZipFile(wheel).read(entry_points).decode()
    for script in ("ddtune", "ddtune-report", "ddtune-server", "ddtune-bench", "ddtune-prediction-study"):
        assert f"\n{script} = " in scripts


@pytest.mark.cli
@pytest.mark.slow  # (a venv and a run, 10-15 s; CI installs the project from its files and runs the suite on it)
def test_the_installed_wheel_runs_from_an_empty_folder(wheel, tmp_path):
    """``pip install`` (not editable) into a new virtual environment (the dependencies from this one's
    site), then ``python -m pipeline plant=g1 method=vrft`` in an empty folder writes its outputs there,
    with the code and configs of the installed package, not of the checkout."""
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)], cwd=tmp_path)
    python = venv / "bin" / "python"
    _run([str(python), "-m", "pip", "install", "--quiet", "--no-deps", str(wheel)], cwd=tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("MLFLOW_TRACKING_URI", "PYTHONPATH")}
    res = _run([str(python), "-m", "pipeline", "plant=g1", "method=vrft", "data.duration=20", "plots=false"], cwd=empty,
               env=env)
    (summary,) = empty.glob("outputs/runs/*/*/summary.json")
    doc = json.loads(summary.read_text())
    assert doc["status"] == "ok" and doc["verdict"] == "improved", doc
    assert (empty / "outputs" / "mlflow.db").is_file() and "verdict: improved" in res.stdout
    # the configs came from the installed package (Hydra records the folder it composed from)
    sources = yaml.safe_load((summary.parent / ".hydra" / "hydra.yaml").read_text())["hydra"]["runtime"]["config_sources"]
    (main,) = [s["path"] for s in sources if s["provider"] == "main"]
    assert Path(main).resolve().is_relative_to(venv.resolve()) and Path(main).name == "conf", main
    assert "usage: ddtune-report" in _run([str(venv / "bin" / "ddtune-report"), "--help"], cwd=empty, env=env).stdout
