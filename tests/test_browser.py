"""The MLflow UI as a user sees it, in a real browser: a small sweep (one process: Hydra's basic
launcher; joblib's is tested in tests/test_bad_input.py) into the
session's fresh tracking server on 127.0.0.1 (``ddtune-server``, which serves the UI as
``mlflow ui`` does), and Playwright driving the system's Chromium (headless; no downloaded browser).
Screenshots go to ``$DDTUNE_TEST_ARTIFACTS`` (default ``outputs/test-artifacts/browser``)."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import pytest

from helpers import (
    ROOT,
    artifact_paths,
    check_artifact,
    check_sweep,
    children,
    cli,
    fetch_artifact,
    parent_of,
    wait_for,
)

# (one sweep, one page; on the xdist worker of the session's tracking server, which tests/test_cluster.py shares)
pytestmark = [pytest.mark.cli, pytest.mark.browser, pytest.mark.xdist_group("server")]
sync_api = pytest.importorskip("playwright.sync_api")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
if CHROMIUM is None:
    pytest.skip("no system Chromium (apt install chromium)", allow_module_level=True)

SWEEP = ("-m", "plant=g1,g2", "method=vrft,frit", "data.duration=20")  # (with figures: the artifacts opened below)
JOB_NAME = re.compile(r"^(g1|g2) · (vrft|frit)$")


def shots() -> Path:
    folder = Path(os.environ.get("DDTUNE_TEST_ARTIFACTS", ROOT / "outputs" / "test-artifacts")) / "browser"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@pytest.fixture(scope="module")
def ui(tracking_server, tmp_path_factory):
    """A 4-job sweep (plant × method) into the session's tracking server (a store of this session),
    checked as every launcher's sweep is: (server URL, the sweep's folder)."""
    cwd = tmp_path_factory.mktemp("ui")
    res = cli("pipeline", *SWEEP, cwd=cwd, env={"MLFLOW_TRACKING_URI": tracking_server})
    check_sweep(res, cwd, tracking_server, jobs=4)
    assert f"MLflow sweep: {tracking_server}/#/experiments/" in res.stdout
    (sweep_dir,) = list(cwd.glob("outputs/multirun/*/*"))
    return tracking_server, sweep_dir, cwd, res.stdout


@pytest.fixture(scope="module")
def browser(ui):
    with sync_api.sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
        yield chromium
        chromium.close()


@pytest.fixture(scope="module")
def page(browser):
    return browser.new_page(viewport={"width": 1600, "height": 1000})


@pytest.fixture
def fresh_page(browser):
    """A page of a new browser context: what a user sees who never opened the UI (no grouping,
    columns or sort kept from another page)."""
    context = browser.new_context(viewport={"width": 1600, "height": 1000})
    yield context.new_page()
    context.close()


def sweep_page(ui, capsys) -> str:
    """The URL ``ddtune-report --ui`` prints (its code, in this process): the classic runs view of the sweep's jobs."""
    from pipeline.tools.report import main

    url, *_ = ui
    capsys.readouterr()
    assert main(["--ui", "--uri", url]) == 0
    link = capsys.readouterr().out.strip().splitlines()[-1]
    assert link.startswith(f"{url}/#/experiments/") and "workflowType=machine_learning&searchFilter=" in link
    return link


def test_grouping_by_method_gives_one_group_per_method_with_unique_job_names(ui, page, capsys):
    page.goto(sweep_page(ui, capsys))
    page.get_by_text("sweep: plant × method, 4 jobs").first.wait_for(timeout=60000)
    page.screenshot(path=str(shots() / "runs.png"))
    page.get_by_role("button", name="Group by").click()
    page.get_by_text("method", exact=True).first.click()
    page.keyboard.press("Escape")
    page.get_by_text("Group: vrft").first.wait_for(timeout=30000)
    page.screenshot(path=str(shots() / "grouped_by_method.png"))
    text = page.inner_text("body")
    assert re.findall(r"Group: (\w+)", text) == ["frit", "vrft"] or sorted(re.findall(r"Group: (\w+)", text)) == [
        "frit", "vrft"]
    names = [line.strip() for line in text.splitlines() if JOB_NAME.match(line.strip())]
    assert sorted(names) == ["g1 · frit", "g1 · vrft", "g2 · frit", "g2 · vrft"]  # unique, in the sweep's order


def test_every_job_shows_its_figures_and_gains_and_the_parent_its_table(ui, page):
    url, sweep_dir, *_ = ui
    parent = parent_of(url, sweep_dir)
    exp = parent.info.experiment_id
    _, jobs = children(url, parent.info.run_id)
    assert len(jobs) == 4
    for run in jobs:
        page.goto(f"{url}/#/experiments/{exp}/runs/{run.info.run_id}")
        page.get_by_text(run.info.run_name).first.wait_for(timeout=60000)
        page.get_by_text("gain.KP").first.wait_for(timeout=30000)
        text = page.inner_text("body")
        for metric in ("J", "J_criterion", "J_track", "overshoot_pct", "settling_time_s", "gain.KP", "gain.KI",
                       "gain.KD"):
            assert re.search(rf"(^|\n){re.escape(metric)}\s", text), (run.info.run_name, metric)
        assert "improved" in text  # its one-line description
    page.screenshot(path=str(shots() / "job.png"), full_page=True)
    page.goto(f"{url}/#/experiments/{exp}/runs/{parent.info.run_id}")
    page.get_by_text(parent.info.run_name).first.wait_for(timeout=60000)
    page.get_by_text("failed jobs: 0").first.wait_for(timeout=30000)
    text = page.inner_text("body")
    page.screenshot(path=str(shots() / "parent.png"), full_page=True)
    assert "python -m pipeline -m plant=g1,g2 method=vrft,frit" in text
    for row in ("0_method=vrft,plant=g1", "3_method=frit,plant=g2"):  # the sweep's table, rendered
        assert row in text, row
    assert "best_J" in text and "mean_J.vrft" in text
    for plant in ("g1", "g2"):  # the winner of each plant, named in the parent's description
        assert re.search(rf"winner of plant={plant}: (vrft|frit) \(J, 1 job each: ", text), plant


def _open(page, url: str) -> None:
    """Load ``url`` afresh (a hash change alone keeps the single-page app's state, an error page too)."""
    page.goto(url)
    page.reload()


def test_every_artifact_of_a_job_and_of_the_parent_opens(ui, page):
    """Through the server as the UI reads them: every artifact of a job and of the sweep's parent
    answers 200, each PNG decodes, each JSON parses; in the browser, a job's figure and the parent's
    sweep figure render and a summary.json shows its text."""
    url, sweep_dir, *_ = ui
    parent = parent_of(url, sweep_dir)
    client, jobs = children(url, parent.info.run_id)
    job = jobs[0]
    exp = parent.info.experiment_id
    for run_id, expected in ((job.info.run_id, {"summary.json", "controller.json", "experiment.csv"}),
                             (parent.info.run_id, {"summary.md", "summary.csv", "sweep.json", "sweep.png"})):
        paths = artifact_paths(client, run_id)
        assert expected <= set(paths) and any(p.endswith(".png") for p in paths), paths
        for path in paths:
            check_artifact(path, fetch_artifact(url, run_id, path))
    figure = next(p for p in artifact_paths(client, job.info.run_id) if p.endswith(".png"))
    for run_id, path in ((job.info.run_id, figure), (parent.info.run_id, "sweep.png")):
        _open(page, f"{url}/#/experiments/{exp}/runs/{run_id}/artifactPath/{path}")
        image = page.locator("img[src*='get-artifact'], img[src^='blob:']").first
        image.wait_for(timeout=60000)
        assert wait_for(lambda: page.evaluate("img => img.complete && img.naturalWidth > 0", image.element_handle()),
                        30, 0.2), path
    page.screenshot(path=str(shots() / "sweep_figure.png"), full_page=True)
    _open(page, f"{url}/#/experiments/{exp}/runs/{job.info.run_id}/artifactPath/summary.json")
    try:
        page.get_by_text("mlflow_run_id").first.wait_for(timeout=60000)  # (a key of summary.json alone)
    finally:
        page.screenshot(path=str(shots() / "summary_json.png"), full_page=True)


def test_the_printed_experiment_link_opens_its_runs_table(ui, fresh_page):
    """The experiment's link as a run prints it ("compare runs: ...") opens the classic runs table,
    the sweep's parent among its rows (its jobs nested under it), not the GenAI traces page (MLflow 3.18's UI keeps its
    GenAI / model-training switch in the browser: the link carries ``workflowType``; the experiment
    is also tagged as a model-training one, for the UIs that read its kind)."""
    from mlflow.tracking import MlflowClient

    from pipeline.record.links import runs_url

    url, sweep_dir, *_ = ui
    parent = parent_of(url, sweep_dir)
    exp = parent.info.experiment_id

    assert MlflowClient(url).get_experiment(exp).tags["mlflow.experimentKind"] == "custom_model_development"
    page = fresh_page
    _open(page, runs_url(url, exp))
    try:
        page.get_by_text(parent.info.run_name).first.wait_for(timeout=60000)
    finally:
        page.screenshot(path=str(shots() / "experiment.png"), full_page=True)
    assert "Send your first trace" not in page.inner_text("body")


def test_which_method_wins_each_plant_takes_two_clicks_from_the_printed_link(ui, fresh_page):
    """The sweep's printed link lists its jobs sorted by J; Group by → plant (two clicks) puts the
    winner of each plant first in its group: the one the console and sweep.json name."""
    import json

    url, sweep_dir, _, stdout = ui
    link = next(line.split("MLflow sweep: ", 1)[1].split()[0] for line in stdout.splitlines()
                if line.startswith("MLflow sweep: "))
    winners = {w["group"].split("=")[1]: w["method"] for w in json.loads((sweep_dir / "sweep.json").read_text())["winners"]}
    page = fresh_page
    _open(page, link)
    page.get_by_text(re.compile(r"^g[12] · (vrft|frit)$")).first.wait_for(timeout=60000)
    page.get_by_role("button", name="Group by").click()  # click 1
    page.get_by_text("plant", exact=True).first.click()  # click 2
    page.keyboard.press("Escape")
    try:
        page.get_by_text("Group: g1").first.wait_for(timeout=30000)
    finally:
        page.screenshot(path=str(shots() / "winners.png"), full_page=True)
    lines = [line.strip() for line in page.inner_text("body").splitlines()]
    first = {}
    for i, line in enumerate(lines):
        if m := re.fullmatch(r"Group: (g[12])", line):
            first[m.group(1)] = next(n for n in lines[i + 1:] if JOB_NAME.match(n)).split(" · ")[1]
    assert first == winners, (first, winners)
