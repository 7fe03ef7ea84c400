"""The real MLflow UI in Debian's headless chromium: a tiny run's page shows its breakdown table and its figures.

`.ci/run` installs chromium and chromium-driver; selenium drives /usr/bin/chromedriver, so nothing is downloaded.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from mlflow.tracking import MlflowClient
from runner_helpers import QUICK, MlflowServer, artifact_paths, run_cli, runs_of, uri_of

from uavexp import tracking

#: Every test here starts processes, servers or trainings: the fast tier leaves them out. One worker of
#: ``--dist loadgroup`` takes them all: one server and one browser for the module.
pytestmark = [pytest.mark.e2e, pytest.mark.xdist_group("mlflow_ui")]

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
#: The smallest complete job: one 64-step rollout, one episode per obstacle count, one trajectory figure.
TINY = [
    *QUICK,
    "train.n_envs=1",
    "train.timesteps=64",
    "algo.kwargs.n_steps=64",
    "algo.kwargs.batch_size=64",
    "algo.kwargs.n_epochs=1",
    "train.torch_threads=1",
    "eval.episodes=1",
    "eval.trajectories=1",
    "render.episodes=0",
    "tracking.log_model=false",
]
FIGURE = "figures/trajectories.png"
#: Without these, chromium tries the (closed) network in the background and stalls.
CHROMIUM_FLAGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-dev-shm-usage",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1400,1000",
]
WAIT_S = 60


def _needs_browser() -> None:
    """Skip without chromium, chromedriver or selenium; under CI (which installs them) fail instead."""
    missing = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.exists()]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("the selenium package (the test extra)")
    if missing:
        why = f"the browser test needs {', '.join(missing)}; `.ci/run` installs Debian's chromium and chromium-driver"
        if os.environ.get("CI"):
            pytest.fail(why)
        pytest.skip(why)


def _png_size(path: Path) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR chunk."""
    return struct.unpack(">II", path.read_bytes()[16:24])


@pytest.fixture(scope="module")
def ui(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """A tiny run in a SQLite store, `mlflow server` on that store, and a headless chromium: their facts and driver."""
    _needs_browser()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    tmp = tmp_path_factory.mktemp("ui")
    uri = uri_of(tmp)
    # The schema first, so that the server and the run can open the store at once (the server takes ~10 s to start).
    MlflowClient(uri).search_experiments()
    # where a run into this SQLite file puts its artifacts
    server = MlflowServer(tmp, uri, ["--default-artifact-root", (tmp / "mlartifacts").as_uri(), "--no-serve-artifacts"])
    driver = None
    try:
        proc = run_cli("uavexp-train", [*TINY, f"tracking.uri={uri}"], tmp, timeout=240)
        assert proc.returncode == 0, proc.stderr[-3000:]
        (run,) = runs_of(uri)
        run_id, exp_id = run.info.run_id, run.info.experiment_id
        assert run.info.artifact_uri.startswith((tmp / "mlartifacts").as_uri())
        assert FIGURE in artifact_paths(MlflowClient(uri), run_id)
        figure = Path(MlflowClient(uri).download_artifacts(run_id, FIGURE, str(tmp)))
        url = server.url
        server.wait_healthy()
        options = webdriver.ChromeOptions()
        options.binary_location = str(CHROMIUM)
        for flag in [*CHROMIUM_FLAGS, f"--user-data-dir={tmp / 'chromium-profile'}"]:
            options.add_argument(flag)
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv("SE_OFFLINE", "true")  # selenium-manager, should it run at all, downloads nothing
            driver = webdriver.Chrome(service=Service(executable_path=str(CHROMEDRIVER)), options=options)
        yield {
            "driver": driver,
            "run_page": f"{url}/#/experiments/{exp_id}/runs/{run_id}",
            "dashboard": tracking.dashboard_url(url, exp_id),  # what the README and every job print
            "run_name": run.info.run_name,
            "completion": {n: run.data.metrics[f"completion_{n}"] for n in (0, 5, 10)},
            "figure": figure,
            "tmp": tmp,
        }
    finally:
        if driver is not None:
            driver.quit()
        server.stop()


def _wait(ui: dict[str, Any], until: Any, what: str, name: str) -> Any:
    """``until(driver)`` once truthy (its value), or a failure with a screenshot and the server's log."""
    from selenium.common.exceptions import TimeoutException
    from selenium.webdriver.support.ui import WebDriverWait

    try:
        return WebDriverWait(ui["driver"], WAIT_S, poll_frequency=0.25).until(until)
    except TimeoutException:
        shot, log = ui["tmp"] / f"{name}.png", (ui["tmp"] / "server.log").read_text()
        ui["driver"].save_screenshot(str(shot))
        pytest.fail(f"{what} not shown in {WAIT_S} s (screenshot: {shot}); server log:\n" + log[-2000:])


@pytest.mark.slow
def test_the_run_page_shows_the_breakdown_table(ui):
    from selenium.webdriver.common.by import By

    driver = ui["driver"]
    driver.get(ui["run_page"])
    # The description (the mlflow.note.content tag, markdown) rendered as an HTML table.
    xpath = "//table[.//th[normalize-space()='completion %']]"
    table = _wait(ui, lambda d: d.find_elements(By.XPATH, xpath), "the breakdown table", "run_page")[0]
    driver.execute_script("arguments[0].scrollIntoView()", table)
    assert table.is_displayed()

    # textContent, not selenium's .text (empty for a row scrolled out of the description's box); one round trip
    rows = driver.execute_script(
        "return [...arguments[0].rows].map(r => [...r.cells].map(c => c.textContent.trim()))", table
    )
    headers, rows = rows[0], rows[1:]
    assert headers[:6] == ["obstacles", "episodes", "completion %", "collision %", "low battery %", "stuck %"], headers
    assert [r[:2] for r in rows] == [["0", "1"], ["5", "1"], ["10", "1"]], rows  # one row per obstacle count


@pytest.mark.slow
def test_the_artifact_view_shows_a_figure(ui):
    driver = ui["driver"]
    driver.get(f"{ui['run_page']}/artifacts/{FIGURE}")
    # The artifact fetched from the server and decoded by the browser: an <img> as large as the logged PNG.
    loaded = (
        "return [...document.images].filter(i => i.src.startsWith('blob:') && i.complete && i.naturalWidth > 0)"
        ".map(i => [i.naturalWidth, i.naturalHeight])"
    )
    sizes = _wait(ui, lambda d: d.execute_script(loaded), f"an image of {FIGURE}", "artifact_view")
    assert tuple(sizes[0]) == _png_size(ui["figure"]), (sizes, _png_size(ui["figure"]))


@pytest.mark.slow
def test_the_dashboard_url_opens_the_runs_table_with_completion_per_obstacle_count(ui):
    """The experiment opens as model training (not MLflow 3's GenAI onboarding), on its runs table, with the
    run and its completion at 0, 5 and 10 obstacles as columns, and the experiment's description above."""
    driver = ui["driver"]
    driver.get(ui["dashboard"])
    headers = ["completion_0", "completion_5", "completion_10"]
    shown = (
        "const t = document.body.innerText;"
        "return arguments[0].every(h => t.includes(h)) && t.includes(arguments[1]) ? t : null"
    )
    text = _wait(ui, lambda d: d.execute_script(shown, headers, ui["run_name"]), "the runs table", "dashboard")
    assert "Send your first trace" not in text
    assert "/runs" in driver.current_url and "workflowType=machine_learning" in driver.current_url
    assert "completion_N" in text  # the experiment's description
    cells = driver.execute_script(
        "return [...document.querySelectorAll('[role=gridcell]')].map(c => c.innerText.trim())"
    )
    for n in (0, 5, 10):  # each run's value is in the table (MLflow prints the metric as it is)
        assert f"{ui['completion'][n]:g}" in cells, (n, cells)
    # The columns by obstacle count, not by name (completion_10 would come before completion_5): the headers in
    # the order the grid displays them (its aria-colindex, not the DOM's order).
    order = driver.execute_script(
        "return [...document.querySelectorAll('[role=columnheader][aria-colindex]')]"
        ".map(h => [Number(h.getAttribute('aria-colindex')), h.innerText.trim()])"
    )
    shown_order = [text for _, text in sorted(order) if text in headers]
    assert shown_order == headers, sorted(order)
