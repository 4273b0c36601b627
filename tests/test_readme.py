"""Every command the README shows runs as written, so the README cannot drift from the code.

Single runs run in-process (the Hydra task function on the composed config, as the CLI does), in
the default suite; the sweeps and the reports that read them run as a user types them, in the
slow suite, in README order in one folder (a report reads the sweep before it). Every sweep is
also composed in the default suite, job by job, so a config error in one shows up there too.
"""

from __future__ import annotations

import re
import shlex
import shutil

import pytest

from helpers import ROOT, Runner, cli, compose

#: Commands that are not the pipeline's, run elsewhere: CI installs and runs the suite; servers
#: (tests/test_cluster.py starts ``python -m pipeline.server`` as the README shows it).
ELSEWHERE = ("pip ", "python -m pytest", "mlflow ui", "python -m pipeline.server")
#: Sweeps that need a cluster: composed here; tests/test_cluster.py runs a sweep through each of these launchers.
CLUSTER = ("hydra/launcher=ray_cluster", "hydra/launcher=slurm")


def readme_commands() -> list[list[str]]:
    """The commands of the README's bash blocks as argument lists (comments and continuations resolved)."""
    text = (ROOT / "README.md").read_text()
    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        for line in re.sub(r"\\\n\s*", " ", block).splitlines():
            for part in line.split("&&"):
                part = part.strip()
                if part.startswith("python -m pipeline") and not part.startswith(ELSEWHERE):
                    out.append(shlex.split(part, comments=True))
    return out


COMMANDS = readme_commands()
SINGLE = [c for c in COMMANDS if c[2] == "pipeline" and "-m" not in c[3:]]
SWEEPS = [c for c in COMMANDS if c[2] == "pipeline" and "-m" in c[3:]]


def test_the_readme_shows_commands_of_every_kind():
    assert len(SINGLE) >= 12 and len(SWEEPS) >= 8
    assert any(c[2] == "pipeline.report" for c in COMMANDS) and any(c[2] == "pipeline.bench" for c in COMMANDS)


@pytest.mark.parametrize("command", SINGLE, ids=lambda c: " ".join(c[3:])[:70] or "main job")
def test_readme_single_run(store, tmp_path, command):
    """Each single run completes with status ok (exit 0), or exits 1 where the README says it does."""
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    run = Runner(store, tmp_path, pin=False)
    overrides = command[3:]
    if any(o.startswith("fail_on=") for o in overrides):
        doc, _ = run(*overrides, expect_fail=True)
        assert doc["status"] == "ok" and doc["verdict"] in overrides[-1]
        return
    doc, _ = run(*overrides)
    assert doc["status"] == "ok", doc["error"]
    assert doc["verdict"] == "improved", doc["reasons"]


@pytest.mark.parametrize("command", SWEEPS, ids=lambda c: " ".join(c[3:])[:70])
def test_readme_sweep_composes(command):
    """The first job of each sweep composes (the whole sweep runs in the slow suite)."""
    overrides = [first_job(o) for o in command[3:] if o != "-m" and not o.startswith("hydra")]
    assert compose(overrides)


def first_job(override: str) -> str:
    """The first value of a swept override: ``seed=0,1`` and ``seed=range(16)`` give ``seed=0``."""
    key, _, value = override.partition("=")
    if m := re.fullmatch(r"range\((\d+)(?:,.*)?\)", value):
        return f"{key}={m.group(1) if ',' in value else 0}"
    if "," in value and "{" not in value and "[" not in value:
        return f"{key}={value.split(',')[0]}"
    return override


@pytest.mark.slow
@pytest.mark.cli
def test_readme_sweeps_and_reports_run_as_written(tmp_path):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    for command in COMMANDS:
        if command in SINGLE or any(c in command for c in CLUSTER):
            continue
        res = cli(*command[2:], cwd=tmp_path, timeout=1800)
        assert res.returncode == 0, (" ".join(command), res.stderr[-2000:])
        if command[2] == "pipeline.report":
            assert ("workflowType=machine_learning" if "--ui" in command else "|") in res.stdout, " ".join(command)
