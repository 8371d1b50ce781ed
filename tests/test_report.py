"""``sags-brax report``: one HTML page per run. Fast: bad input is one line and writes
nothing, the page's content (every eval number in a cell that says what it is, nothing
fetched from a network), several runs side by side, the links from COMPARE.md and
REPORT.md. Slow: a tiny trained run's page opened in headless Chromium (Debian's
``chromium`` and ``chromium-driver``), checked for what a person would see."""

import dataclasses
import json
import math
import os
import re
import shutil
import time

import pytest

import sags_brax
from sags_brax import compare_report
from sags_brax.cli import main
from sags_brax.commands import reproduce_report
from sags_brax.config import Config
from sags_brax.envs.spec import EvalProtocol
from sags_brax.report import page as report_page
from sags_brax.report.runs import METRICS
from sags_brax.rundir import RunDir

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
# a src or href that leaves the file system: http(s) or protocol-relative
REMOTE = re.compile(r"""\b(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", re.I)


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def fake_eval(**changes):
    """An eval.json of made-up numbers, with as many digits as real ones."""
    row = {"coverage": 0.12345678, "coverage_cells": 49, "displacement": 0.73456789,
           "goal_hit": 0.58, "goal_end": 0.42, "goal_dist": 0.1567891, "goal_steps": 213.46,
           "waypoint_done": 0.3, "goal_rule": "planner"}
    ev = {**row, "log_q": 0.61803399,
          "random_policy": {**row, "coverage": 0.0875, "goal_hit": 0.0, "goal_end": 0.0},
          "untrained": {**row, "log_q": -0.1136934757, "coverage": 0.215},
          "seed": 1000, "env": "amoeba", "features": "xy", "method": "sags",
          "protocol": dataclasses.asdict(EvalProtocol()), "env_steps": 800,
          "train_wall_time": 12.5, "iterations": 2, "stopped_early": False, "stopped_by": None}
    ev.update(changes)
    return ev


def fake_run(path, ev=None, seed=0, provenance=True):
    """A run directory as training leaves it (config, metrics, eval, provenance), no
    networks: enough for a page without figures or videos."""
    run = RunDir(str(path))
    os.makedirs(run.path)
    run.write_config(Config(skills=2, iterations=2, num_envs=8, episode_length=50,
                            buffer_size=800, q_updates=10, seed=seed))
    for it in (1, 2):
        run.append_metrics({"iteration": it, "env_steps": 400 * it, "wall_time": 6.0 * it,
                            "log_q": 0.1 * it, "reward": 0.2 * it, "entropy": 1.5 - 0.1 * it,
                            "q_loss": 3.0 / it, "val_goal_hit": 0.5 * it})
    if ev is not False:
        run.write_eval(ev or fake_eval())
    if provenance:
        run.add_provenance({"command": "sags-brax train --skills 2", "commit": "abc123",
                            "date": "2026-12-23T10:00:00+00:00", "cores": 2,
                            "devices": ["TFRT_CPU_0"]})
    return run.path


def table_cells(html: str) -> list[dict]:
    """The eval table's cells: their ``data-*`` attributes and shown text."""
    pat = re.compile(r'<td class="num" data-run="(\d+)" data-row="(\w+)" data-metric="(\w+)" '
                     r'data-value="([^"]*)">([^<]*)</td>')
    return [{"run": int(r), "row": row, "metric": m,
             "value": json.loads(v.replace("&quot;", '"')), "text": t}
            for r, row, m, v, t in pat.findall(html)]


def check_cells(cells: list[dict], evals: list[dict]) -> None:
    """Every number of every eval's rows is in the table, its data value and its text
    the eval's (the text to the 4 digits shown)."""
    seen = set()
    for c in cells:
        ev = evals[c["run"]]
        want = (ev if c["row"] == "trained" else ev[c["row"]]).get(c["metric"])
        assert c["value"] == want, c
        if want is None:
            assert c["text"] == "–", c
        else:
            assert math.isclose(float(c["text"]), want, rel_tol=5e-4), c
        seen.add((c["run"], c["row"], c["metric"]))
    for k, ev in enumerate(evals):
        for row, rec in (("trained", ev), ("random_policy", ev.get("random_policy")),
                         ("untrained", ev.get("untrained"))):
            for m in METRICS:
                if rec and rec.get(m) is not None:
                    assert (k, row, m) in seen, (k, row, m)


def assert_offline(html: str) -> None:
    assert not REMOTE.search(html), REMOTE.search(html).group(0)
    for tag in ("<script", "<link", "@import", "url("):
        assert tag not in html.lower(), tag


# ---------------------------------------------------------------------- bad input
def test_no_such_run(capsys, tmp_path):
    code, out, err = run_cli(capsys, "report", "--run", tmp_path / "nowhere")
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [
        f"sags-brax: error: run directory '{tmp_path / 'nowhere'}' does not exist"]
    assert os.listdir(tmp_path) == []


def test_run_without_eval(capsys, tmp_path):
    run = fake_run(tmp_path / "r", ev=False)
    code, _, err = run_cli(capsys, "report", "--run", run)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"'{run}' has no eval.json" in err
    assert sorted(os.listdir(run)) == ["config.json", "metrics.jsonl", "provenance.json"]


@pytest.mark.parametrize("out, message", [
    ("{tmp}/afile/page.html", "--out '{tmp}/afile/page.html' cannot be written: "
                              "'{tmp}/afile' is not a folder"),
    ("{tmp}/afile/deeper/page.html", "cannot be written: '{tmp}/afile' is not a folder"),
    ("{tmp}/page.txt", "--out '{tmp}/page.txt' must name an HTML file"),
    ("{tmp}/adir.html", "--out '{tmp}/adir.html' is a folder"),
])
def test_bad_out_writes_nothing(capsys, tmp_path, out, message):
    run = fake_run(tmp_path / "r")
    (tmp_path / "afile").write_text("not a folder")
    (tmp_path / "adir.html").mkdir()
    before = sorted(os.listdir(tmp_path))
    code, _, err = run_cli(capsys, "report", "--run", run, "--out", out.format(tmp=tmp_path))
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert message.format(tmp=tmp_path) in err
    assert sorted(os.listdir(tmp_path)) == before and "report.html" not in os.listdir(run)


def test_a_run_given_twice(capsys, tmp_path):
    run = fake_run(tmp_path / "r")
    code, _, err = run_cli(capsys, "report", "--run", run, "--run", run)
    assert code == 2 and f"run '{run}' is given twice" in err


# ----------------------------------------------------------------- what it shows
def test_page_shows_the_run_and_its_eval(tmp_path, capsys):
    ev = fake_eval(stopped_by="rule", stopped_early=True)
    run = fake_run(tmp_path / "r", ev)
    code, out, _ = run_cli(capsys, "report", "--run", run, "--no-figures", "--no-video")
    assert code == 0 and out.strip() == os.path.join(run, "report.html")
    html = open(out.strip(), encoding="utf-8").read()
    assert_offline(html)
    check_cells(table_cells(html), [ev])
    for text in ("amoeba, sags, 2 skills, seed 0", "soft_q (auto)", "800",
                 "12.5 s", "the amoeba stopping rule at iteration 2 of 2",
                 "<code>iterations=2</code>", "<code>q_updates=10</code>",
                 "<code>sags-brax train --skills 2</code> at commit <code>abc123</code>",
                 "2 cores", "TFRT_CPU_0", "random actions", "untrained agent",
                 "the fraction of the 400 cells of side 0.1 of the arena",
                 "within 0.05 of at any of 400 steps", "SAGS&#x27;s eq. 13"):
        assert text in html, text
    # the curves and the stopping checks: embedded PNGs
    assert html.count('<img src="data:image/png;base64,') == 2
    assert "sags-brax render --run" in html  # no video, and how to film one


def test_page_without_provenance_says_so(tmp_path):
    run = fake_run(tmp_path / "r", provenance=False)
    html = open(sags_brax.report(run, figures=False, video=False), encoding="utf-8").read()
    assert "not recorded (trained from Python" in html


def test_several_runs_side_by_side(tmp_path):
    evs = [fake_eval(coverage=0.5 + 0.1 * s, seed=1000 + s) for s in range(2)]
    runs = [fake_run(tmp_path / "sweep" / f"seed{s}", evs[s], seed=s) for s in range(2)]
    own = sags_brax.report(runs[0], figures=False, video=False)
    path = sags_brax.report(runs, figures=False, video=False)
    assert path == str(tmp_path / "sweep" / "report.html")
    html = open(path, encoding="utf-8").read()
    assert_offline(html)
    check_cells(table_cells(html), evs)
    assert "The runs side by side" in html and "seed1" in html
    assert f'href="{os.path.relpath(own, tmp_path / "sweep")}"' in html  # seed0's own page
    assert html.count("seed 1000") == 1 and html.count("seed 1001") == 1


def test_values_as_the_table_shows_them():
    assert [report_page.number(v) for v in (None, 49, 400.0, 0.0, 0.12345678, 213.46,
                                            float("nan"))] == \
        ["–", "49", "400", "0", "0.1235", "213.5", "–"]


def test_compare_and_reproduce_link_each_runs_page(tmp_path):
    runs = [fake_run(tmp_path / "runs" / m / "seed0") for m in ("sags", "diayn")]
    sags_brax.report(runs[0], figures=False, video=False)  # diayn's has no page
    folder = str(tmp_path / "results")
    result = {"methods": {m: {"runs": [{"member": "seed0", "run_dir": r}]}
                          for m, r in zip(("sags", "diayn"), runs, strict=True)}}
    assert compare_report.page_links(result, folder) == (
        "Each run's page (`sags-brax report`): SAGS [seed0](../runs/sags/seed0/report.html).")
    line = reproduce_report.page_links([{"seed": 0, "run_dir": runs[0]},
                                        {"seed": 1, "run_dir": runs[1]}], folder)
    assert line == ("Each run's page (`sags-brax report`): "
                    "[seed 0](../runs/sags/seed0/report.html).")


# ------------------------------------------------------------- in a real browser
@pytest.fixture
def browser(monkeypatch):
    """Headless Debian Chromium through its own chromedriver; Selenium Manager (which
    would download a browser or driver) must not run."""
    if not (os.path.isfile(CHROMIUM) and os.path.isfile(CHROMEDRIVER)):
        pytest.skip(f"needs Debian's chromium and chromium-driver ({CHROMIUM}, "
                    f"{CHROMEDRIVER}; .ci/apt-packages.txt)")
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.selenium_manager import SeleniumManager

    def refuse(*args, **kwargs):
        raise AssertionError("Selenium Manager ran: it may download a browser")

    monkeypatch.setattr(SeleniumManager, "binary_paths", refuse)
    opts = Options()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--mute-audio",
                "--window-size=1280,1000", "--autoplay-policy=no-user-gesture-required"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    yield driver
    driver.quit()


def requested_urls(driver) -> list[str]:
    """Every URL the page asked for, from the DevTools network events."""
    urls = []
    for entry in driver.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg["method"] == "Network.requestWillBeSent":
            urls.append(msg["params"]["request"]["url"])
    return urls


def wait_for(driver, script: str, seconds: float = 30.0):
    """The value of ``script`` once it is truthy (polled), else an assertion error."""
    deadline = time.time() + seconds
    while time.time() < deadline:
        value = driver.execute_script(script)
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for: {script}")


def check_videos_play(driver) -> list[float]:
    """Every video has a duration over 1 s and plays: its time advances. Returns the
    durations."""
    n = driver.execute_script("return document.querySelectorAll('video').length")
    durations = []
    for k in range(n):
        video = f"document.querySelectorAll('video')[{k}]"
        wait_for(driver, f"return {video}.readyState >= 1")  # its metadata
        duration = driver.execute_script(f"return {video}.duration")
        assert duration > 1.0, (k, duration)
        played = driver.execute_async_script(
            f"const done = arguments[arguments.length - 1]; {video}.play().then("
            "() => done('playing'), e => done(String(e)));")
        assert played == "playing", played
        t0 = driver.execute_script(f"return {video}.currentTime")
        time.sleep(1.0)
        t1 = driver.execute_script(f"return {video}.currentTime")
        assert t1 > t0, (k, t0, t1)
        durations.append(duration)
    return durations


@pytest.mark.slow  # some 2.5 min on 2 cores: a run, its eval, 6 figures, a video; fast: above
def test_report_in_a_real_browser(tmp_path, capsys, tiny_config, gl, browser):
    cfg = tmp_path / "tiny.json"
    cfg.write_text(json.dumps(tiny_config().to_dict()))
    run = str(tmp_path / "tiny")
    assert main(["train", "--config", str(cfg), "--out", run, "--quiet"]) == 0
    capsys.readouterr()
    code, out, _ = run_cli(capsys, "report", "--run", run)
    page_path = out.strip()
    assert code == 0 and page_path == os.path.join(run, "report.html")
    assert os.path.isfile(os.path.join(run, "render.mp4"))  # filmed: the run had no video
    html = open(page_path, encoding="utf-8").read()
    assert_offline(html)
    ev = RunDir(run).eval()

    browser.get("file://" + os.path.abspath(page_path))
    wait_for(browser, "return document.readyState === 'complete'")
    # every image loaded, with a size
    images = wait_for(browser, "const im = Array.from(document.images); return im.every("
                      "i => i.complete) && im.map(i => i.naturalWidth)")
    assert len(images) >= 5 and all(w > 0 for w in images), images  # curves + figures
    durations = check_videos_play(browser)
    assert len(durations) == 1
    # the eval table, as the browser shows it, against eval.json
    cells = browser.execute_script(
        "return Array.from(document.querySelectorAll('td[data-metric]')).map(c => ({run: "
        "+c.dataset.run, row: c.dataset.row, metric: c.dataset.metric, value: "
        "JSON.parse(c.dataset.value), text: c.innerText.trim()}))")
    check_cells(cells, [ev])
    # nothing left the file system, and nothing went wrong
    urls = requested_urls(browser)
    assert "file://" + os.path.abspath(page_path) in urls
    assert all(u.startswith(("file:", "data:")) for u in urls), \
        [u[:80] for u in urls if not u.startswith(("file:", "data:"))]
    problems = [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "WARNING")]
    assert problems == []
    # what a person sees: the whole page (look at it)
    height = browser.execute_script("return document.documentElement.scrollHeight")
    browser.set_window_size(1280, height + 200)
    shot = tmp_path / "report.png"
    assert browser.save_screenshot(str(shot))
    keep = os.environ.get("SAGS_BRAX_REPORT_SHOT")  # a copy to look at after the test
    if keep:
        shutil.copy(shot, keep)
    print(f"screenshot of the report: {shot}")
