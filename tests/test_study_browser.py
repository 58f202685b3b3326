"""moglow study end to end in a real headless browser (Debian's chromium driven by Selenium):
a study made from tiny takes, rated by two simulated raters through the page (one scores the
bottom line 5 and is excluded), one closing the tab half-way and resuming; then analysed.

Needs chromium and chromedriver (.ci/run installs them); skipped without them.
MOGLOW_STUDY_SCREENSHOT=PATH saves a screenshot of the page, a video played and ready to rate
(how docs/study.png is made)."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import threading
import time

import pytest
from study_takes import study_inputs
from test_studio_browser import browser  # noqa: F401  (the fixture)
from test_studio_browser import until as _until

from moglow.study import analyse_study, create_study
from moglow.study.app import create_study_app

pytestmark = pytest.mark.slow
CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")


def make_study(tmp_path):
    """The folder of a study of tiny takes: 1 practice video, then 5 rated (one bottom line)."""
    systems, speech, _ = study_inputs(tmp_path / "in")
    manifest = create_study(
        tmp_path / "study",
        systems,
        speech,
        bottom_lines=["frozen"],
        bottom_line_count=1,
        clip_seconds=1.0,
        max_segments=2,
        training=1,
        size=(256, 320) if os.environ.get("MOGLOW_STUDY_SCREENSHOT") else (64, 80),
    )
    return manifest.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def serving(app, port):
    """uvicorn serving `app` on 127.0.0.1:port in a thread (trusting X-Forwarded-* from 127.0.0.1)."""
    import uvicorn

    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", lifespan="off"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.05)
    try:
        yield
    finally:
        server.should_exit = True
        thread.join(10)


@pytest.fixture
def study(tmp_path):
    folder, port = make_study(tmp_path), free_port()
    with serving(create_study_app(folder), port):
        yield folder, f"http://127.0.0.1:{port}/"


def until(driver, script):
    """The studio test's wait, with the study's 60 s limit."""
    return _until(driver, script, seconds=60.0)


def rate_one(driver, score_of):
    """Play the current video to its end and rate it; returns the stimulus rated."""
    state = driver.execute_script("return window.study.state")
    until(driver, "!document.getElementById('play').disabled")
    buttons = driver.find_elements("css selector", "#scale button")
    assert all(not b.is_enabled() for b in buttons)  # no rating before the video has played
    driver.find_element("id", "play").click()
    until(driver, "window.study.ended")
    assert driver.execute_script("return document.getElementById('video').ended")
    done = state["done"]
    if os.environ.get("MOGLOW_STUDY_SCREENSHOT") and done == 1:
        driver.save_screenshot(os.environ["MOGLOW_STUDY_SCREENSHOT"])
    buttons[score_of(state["next"]) - 1].click()
    until(driver, f"window.study.state.done > {done} || window.study.state.next === null")
    return state["next"]["stimulus"]


def test_two_raters_in_a_browser(study, browser):  # noqa: F811
    folder, url = study
    manifest = json.loads((folder / "study.json").read_text())
    bottom = {s["id"] for s in manifest["stimuli"] if s["bottom_line"]}
    honest = {"GT": 4, "OTHER": 3, "BL-frozen": 1}
    conditions = {s["id"]: s["condition"] for s in manifest["stimuli"]}
    for _rater, score_of in (("careful", lambda n: honest[conditions[n["stimulus"]]]), ("careless", lambda n: 5)):
        browser.delete_all_cookies()
        browser.get(url)
        browser.execute_script("localStorage.clear()")
        browser.get(url)
        until(browser, "document.getElementById('intro-question').textContent")
        assert "How human-like" in browser.find_element("id", "intro-question").text
        browser.find_element("id", "start").click()
        until(browser, "window.study.state && window.study.state.next")
        rated = [rate_one(browser, score_of) for _ in range(3)]
        assert "Video 4 of 6" in browser.find_element("id", "progress").text
        browser.get(url)  # the tab closed and opened again at the study's address: resumes
        until(browser, "window.study.state && window.study.state.done === 3")
        while browser.execute_script("return window.study.state.next !== null"):
            rated.append(rate_one(browser, score_of))
        until(browser, "!document.getElementById('finished').hidden")
        assert browser.find_element("id", "rater-id").text == browser.execute_script("return window.study.state.rater")
        assert sorted(rated[1:]) == sorted(conditions) and bottom <= set(rated)
    analyse_study(folder)
    result = json.loads((folder / "analysis" / "analysis.json").read_text())
    assert result["raters"] == 2 and len(result["excluded_raters"]) == 1
    assert result["conditions"]["GT"]["mean"] == 4 and result["conditions"]["OTHER"]["mean"] == 3
    assert result["excluded_fraction"] == pytest.approx(0.5)


@pytest.mark.parametrize("strip", [True, False], ids=["proxy-strips-prefix", "proxy-passes-prefix"])
def test_a_rater_behind_a_reverse_proxy_at_a_path_prefix(tmp_path, browser, strip):  # noqa: F811
    """The study at http://127.0.0.1:PROXY/study/ through a reverse proxy (tests/reverse_proxy.py,
    nginx's defaults: the upstream's Host, X-Forwarded-*) and `public_url`: a rater opens the
    bare prefix, rates every video and resumes after closing the tab; the rater's address seen
    by the per-address limit is the forwarded one."""
    from reverse_proxy import ReverseProxy

    folder, port, proxy_port = make_study(tmp_path), free_port(), free_port()
    public = f"http://127.0.0.1:{proxy_port}/study/"
    app = create_study_app(folder, public_url=public)
    proxy = ReverseProxy(f"http://127.0.0.1:{port}", "/study", strip=strip)
    with serving(app, port), serving(proxy, proxy_port):
        browser.get(public[:-1])  # the bare prefix: redirected to /study/
        until(browser, "document.getElementById('intro-question').textContent")
        assert browser.current_url == public
        browser.find_element("id", "start").click()
        until(browser, "window.study.state && window.study.state.next")
        assert browser.current_url.startswith(public + "?rater=")
        rated = [rate_one(browser, lambda n: 3) for _ in range(2)]
        browser.get(public)  # closed and opened again
        until(browser, "window.study.state && window.study.state.done === 2")
        while browser.execute_script("return window.study.state.next !== null"):
            rated.append(rate_one(browser, lambda n: 3))
        until(browser, "!document.getElementById('finished').hidden")
        assert browser.find_element("id", "error").text == ""
    manifest = json.loads((folder / "study.json").read_text())
    assert sorted(rated[1:]) == sorted(s["id"] for s in manifest["stimuli"])
    assert set(app.state.new_raters._events) == {"203.0.113.7"}  # X-Forwarded-For, trusted from 127.0.0.1
