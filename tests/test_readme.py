"""Every command the README and the docs show runs as written, so they cannot drift from the code.

Single runs run in-process (the Hydra task function on the composed config, as the CLI does), in
the default suite; the sweeps and the side commands (reports, the bench, the prediction study) run
as a user types them, in the slow suite, in document order in one folder (a report reads the sweep
before it). Every sweep is also composed in the default suite, job by job, so a config error in
one shows up there too.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess

import pandas as pd
import pytest

from helpers import ROOT, Runner, as_typed, compose

#: The documents whose ``bash`` blocks are run.
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
#: The project's commands: ``python -m pipeline`` and the console scripts ``pyproject.toml`` installs.
SCRIPTS = ("ddtune", "ddtune-report", "ddtune-server", "ddtune-bench", "ddtune-prediction-study", "ddtune-emulate")
#: Commands run elsewhere: CI installs and runs the suite; servers (tests/test_cluster.py starts
#: ``ddtune-server`` as the docs show it; tests/test_device.py the emulator, ``ddtune-emulate``, and
#: the device sessions against it).
ELSEWHERE = ("ddtune-server", "ddtune-emulate")
#: Sweeps that need a cluster: composed here; tests/test_cluster.py runs a sweep through each of these launchers.
CLUSTER = ("hydra/launcher=ray_cluster", "hydra/launcher=slurm")


#: The verdict a document states beside a command, in its comment: ``# verdict no_better: ...``.
STATED = re.compile(r"#.*\bverdict (unstable|suspect|no_better|improved)\b")


def documented_commands() -> list[list[str]]:
    """The project's commands in the documents' bash blocks, as argument lists (comments and
    continuations resolved, ``&&`` chains split, each command once, in document order)."""
    out: list[list[str]] = []
    for doc in DOCUMENTS:
        for block in re.findall(r"```bash\n(.*?)```", doc.read_text(), re.S):
            for line in re.sub(r"\\\n\s*", " ", block).splitlines():
                for part in line.split("&&"):
                    argv = shlex.split(part.strip(), comments=True)
                    module = argv[:2] == ["python", "-m"] and len(argv) > 2 and argv[2].split(".")[0] in ("pipeline",
                                                                                                       "plants")
                    project = module or (bool(argv) and argv[0] in SCRIPTS)
                    if project and argv[0] not in ELSEWHERE and argv not in out:
                        out.append(argv)
                        if m := STATED.search(line):
                            VERDICT_STATED[tuple(argv)] = m.group(1)
                        SWEEP_VERDICTS[tuple(argv)] = {"improved", *STATED_ANY.findall(line.partition("#")[2])}
    return out


def output_blocks() -> dict[tuple[str, ...], list[str]]:
    """The output a document shows right after a ``bash`` block of one project command (a plain
    ````` block), by command: its lines, ``…`` standing for what differs from run to run (folders,
    run ids, times) or for lines left out."""
    out: dict[tuple[str, ...], list[str]] = {}
    for doc in DOCUMENTS:
        for cmd, shown in re.findall(r"```bash\n([^`]*?)```\n\n```\n(.*?)```", doc.read_text(), re.S):
            argvs = [shlex.split(line, comments=True) for line in cmd.strip().splitlines()]
            argvs = [a for a in argvs if a]
            if len(argvs) == 1:
                out[tuple(argvs[0])] = [line for line in shown.splitlines() if line.strip() not in ("", "…")]
    return out


def assert_shown(command: list[str], printed: str) -> None:
    """Every line the document shows under ``command`` is a line it printed (``…``: anything)."""
    lines = printed.splitlines()
    for shown in OUTPUTS.get(tuple(command), []):
        pattern = re.compile(".*".join(re.escape(part) for part in shown.split("…")))
        assert any(pattern.fullmatch(line) for line in lines), (" ".join(command), shown)


#: Commands whose document states a verdict other than ``improved`` beside them (and why).
VERDICT_STATED: dict[tuple[str, ...], str] = {}
#: Every verdict a command's comment names (``# G4: verdict unstable ...``): a sweep's jobs get
#: only these (and ``improved``).
SWEEP_VERDICTS: dict[tuple[str, ...], set[str]] = {}
STATED_ANY = re.compile(r"\bverdict (unstable|suspect|no_better|improved)\b")


def _is_run(argv: list[str]) -> bool:
    return argv[:3] == ["python", "-m", "pipeline"] or argv[0] == "ddtune"


def _overrides(argv: list[str]) -> list[str]:
    return argv[3:] if argv[0] == "python" else argv[1:]


COMMANDS = documented_commands()
OUTPUTS = output_blocks()
#: ``python -m pipeline --help`` runs in :func:`test_help_is_the_projects_and_its_examples_compose`.
HELP = [c for c in COMMANDS if _is_run(c) and "--help" in c]
#: Sessions on a live device: tests/test_device.py runs them against the emulator the document starts.
DEVICE = [c for c in COMMANDS if _is_run(c) and "plant=device" in c]
SINGLE = [c for c in COMMANDS if _is_run(c) and "-m" not in _overrides(c) and c not in HELP and c not in DEVICE]
SWEEPS = [c for c in COMMANDS if _is_run(c) and "-m" in _overrides(c)]


def test_the_documents_show_commands_of_every_kind():
    assert len(SINGLE) >= 12 and len(SWEEPS) >= 8
    assert {k for k in OUTPUTS if list(k) in SINGLE} and {k for k in OUTPUTS if list(k) in SWEEPS}
    assert any(c[0] == "ddtune-report" for c in COMMANDS) and any(c[0] == "ddtune-bench" for c in COMMANDS)
    assert any(c[0] == "ddtune-prediction-study" for c in COMMANDS)


@pytest.mark.parametrize("command", SINGLE, ids=lambda c: " ".join(_overrides(c))[:70] or "main job")
def test_documented_single_run(store, tmp_path, command, capsys):
    """Each single run completes with status ok (exit 0), or exits 1 where the document says it does,
    and prints what the document shows under it."""
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    run = Runner(store, tmp_path, pin=False)
    overrides = _overrides(command)
    if any(o.startswith("fail_on=") for o in overrides):
        doc, _ = run(*overrides, expect_fail=True)
        assert doc["status"] == "ok" and doc["verdict"] in overrides[-1]
        return
    capsys.readouterr()
    doc, _ = run(*overrides)
    assert doc["status"] == "ok", doc["error"]
    # a verdict other than improved is stated beside the command, with its reason
    assert doc["verdict"] == VERDICT_STATED.get(tuple(command), "improved"), doc["reasons"]
    assert_shown(command, capsys.readouterr().out)


@pytest.mark.parametrize("command", SWEEPS, ids=lambda c: " ".join(_overrides(c))[:70])
def test_documented_sweep_composes(command):
    """The first job of each sweep composes (the whole sweep runs in the slow suite)."""
    overrides = [first_job(o) for o in _overrides(command) if o != "-m" and not o.startswith("hydra")]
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
def test_documented_sweeps_and_side_commands_run_as_written(tmp_path):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    for command in COMMANDS:
        if command in SINGLE or command in DEVICE or any(c in command for c in CLUSTER):
            continue  # (the device sessions run against the emulators their document starts: test_device.py)
        before = set((tmp_path / "outputs").glob("multirun/*/*/summary.csv"))
        long = command == ["ddtune-bench"]  # (25-35 min alone: 200-job studies on three launchers; more beside others)
        res = subprocess.run(as_typed(command), cwd=tmp_path, env=env, capture_output=True, text=True,
                             timeout=5400 if long else 1800)
        assert res.returncode == 0, (" ".join(command), res.stderr[-2000:])
        assert_shown(command, res.stdout)
        if command in SWEEPS:  # (a verdict other than improved is stated beside the sweep, with its reason)
            table = sorted(set((tmp_path / "outputs").glob("multirun/*/*/summary.csv")) - before)
            assert table, " ".join(command)
            got = set(pd.read_csv(table[-1])["verdict"])
            assert got <= SWEEP_VERDICTS[tuple(command)], (" ".join(command), got)
        if command[0] == "ddtune-report":
            assert ("workflowType=machine_learning" if "--ui" in command else "|") in res.stdout, " ".join(command)


def test_help_is_the_projects_and_its_examples_compose(monkeypatch, capsys):
    """``python -m pipeline --help`` (as the README shows it; the entry point ``python -m pipeline``
    runs, in this process): what the tool does, every group with its options, and six examples,
    each of which composes."""
    from helpers import entry_point

    assert HELP == [["python", "-m", "pipeline", "--help"]]
    code, out, _ = entry_point(monkeypatch, capsys, "--help")
    assert code == 0 and out.startswith("ddtune: tune a controller"), out[:500]
    for group in ("plant", "method", "data", "controller", "optimiser", "experiment", "case"):
        options = sorted(p.stem for p in (ROOT / "conf" / group).glob("*.yaml"))
        assert f"\n{group}: {', '.join(options)}\n" in out, group
    examples = [line.strip() for line in out.split("Examples:\n")[1].split("\n\n")[0].splitlines()]
    assert len(examples) == 6
    for line in examples:
        argv = shlex.split(re.split(r"\s{3,}", line)[0])
        assert argv[:3] == ["python", "-m", "pipeline"], line
        compose([a for a in argv[3:] if a != "-m"])  # (a sweep's first job: each of its values composes)
