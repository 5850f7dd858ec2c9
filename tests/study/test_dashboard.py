"""``studyctl serve``: the JSON API says what the records say and touches nothing; a real
headless browser watches a running study's cases turn to done and its convergence plots
gain points."""

from __future__ import annotations

import contextlib
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fourdp.study.status import study_status

from .conftest import SMALL, make_dir

STUDYCTL = Path(sys.executable).with_name("studyctl")


def _snapshot(folder: Path) -> dict:
    return {p: (p.stat().st_mtime_ns, p.stat().st_size) for p in folder.rglob("*")}


def test_api_lists_the_studies_and_serves_each_as_its_record_says(small_reference, tmp_path):
    import httpx
    runs = tmp_path / "runs"
    runs.mkdir()
    shutil.copy(small_reference, runs / "small.h5")
    (runs / "not_a_study.h5").write_bytes(b"junk")
    before = _snapshot(runs)
    with _server(runs) as base:
        studies = httpx.get(f"{base}/api/studies").json()["studies"]
        d = httpx.get(f"{base}/api/studies/small").json()
        missing = httpx.get(f"{base}/api/studies/nope")
        page = httpx.get(f"{base}/study/small").text
    status = study_status(runs / "small.h5")
    assert [s["name"] for s in studies] == ["small"]
    assert studies[0]["counts"] == status["counts"] and studies[0]["complete"]
    assert [c["key"] for c in d["cases"]] == [c["key"] for c in status["cases"]]
    for case in d["cases"]:
        assert len(case["series"]) == case["iterations"]      # one point per evaluation
        assert [p["i"] for p in case["series"]] == list(range(case["iterations"]))
    assert d["table"]["title"] == "Small table" and len(d["table"]["rows"]) == 4
    assert missing.status_code == 404 and "no study 'nope'" in missing.json()["error"]
    assert "<title>small</title>" in page and "/api/studies/small" in page
    assert 'src="http' not in page and "https://" not in page   # nothing from elsewhere
    assert _snapshot(runs) == before                          # read only


@contextlib.contextmanager
def _server(runs: Path, cwd: Path | None = None):
    """``studyctl serve RUNS`` on a free port until the block ends; yields its base URL."""
    import httpx
    port = _free_port()
    proc = subprocess.Popen([str(STUDYCTL), "serve", str(runs), "--port", str(port)],
                            cwd=cwd, stderr=subprocess.PIPE, text=True)
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(100):
            try:
                httpx.get(f"{base}/api/studies", timeout=1.0)
                break
            except httpx.TransportError:
                time.sleep(0.1)
        yield base
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _browser():
    chrome = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not (chrome and driver):
        pytest.skip("no Chromium and chromedriver here (Debian: apt-get install chromium "
                    "chromium-driver; make test installs them when run as root)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    opts = webdriver.ChromeOptions()
    opts.binary_location = chrome
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
                "--window-size=1300,1000"):
        opts.add_argument(arg)
    return webdriver.Chrome(service=Service(driver), options=opts)


#: a longer small study (12 cases, one after another), so that it runs while watched
LONGER = SMALL.replace("values = [1.0, 3.0]", "values = [1.0, 2.0, 3.0]") \
    .replace("zip = { \"design.variables[0].bounds\" = [[20.0, 60.0], [20.0, 70.0]] }",
             "zip = { \"design.variables[0].bounds\" = [[20.0, 60.0], [20.0, 60.0], "
             "[20.0, 70.0]] }") \
    .replace("values = [15.0, 30.0]", "values = [12.0, 15.0, 18.0, 30.0]")


_STATE = """return [[...document.querySelectorAll('#cases td:nth-child(2)')].map(c => c.textContent),
 [...document.querySelectorAll('#plots svg[data-points]')].map(s => [s.parentElement.id,
  +s.dataset.points]), document.getElementById('results').textContent];"""


def test_a_browser_watches_a_running_study_to_its_end(tmp_path):
    browser = _browser()
    study = make_dir(tmp_path, study=LONGER)
    (tmp_path / "runs").mkdir()
    run = None
    try:
        with _server(tmp_path / "runs") as base:
            run = subprocess.Popen([str(STUDYCTL), "run", study.name], cwd=tmp_path,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            browser.get(f"{base}/study/small")
            seen, totals, results = set(), [], ""
            deadline = time.monotonic() + 90
            while time.monotonic() < deadline:
                statuses, plots, results = browser.execute_script(_STATE)
                seen.update(statuses)
                totals.append(sum(n for _, n in plots))  # points on the page's plots
                if run.poll() is not None and len(statuses) == 12 and \
                        all(s in ("done", "failed") for s in statuses) and \
                        "Small table" in results:
                    break
                time.sleep(0.2)
            assert run.wait(timeout=60) in (0, 4)              # 4: a target out of reach
            assert len(statuses) == 12 and all(s in ("done", "failed") for s in statuses)
            assert "running" in seen                           # watched while it ran
            # the plots gained points while it ran, refresh after refresh (one case's seven
            # evaluations may all fall between two refreshes on a busy machine)
            assert len(set(totals)) >= 3 and totals == sorted(totals)
            assert "Small table" in results                    # the results, once complete
            browser.save_screenshot(str(tmp_path / "dashboard.png"))
            assert (tmp_path / "dashboard.png").stat().st_size > 10_000
    finally:
        browser.quit()
        if run is not None and run.poll() is None:
            run.kill()
