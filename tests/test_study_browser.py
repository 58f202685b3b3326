"""moglow study end to end in a real headless browser (Debian's chromium driven by Selenium):
a study made from tiny takes, rated by two simulated raters through the page (one scores the
bottom line 5 and is excluded), one closing the tab half-way and resuming, a video replayed;
then analysed. And the layout: at 1000x900 the rating scale and its anchors are on screen.

Needs chromium and chromedriver (.ci/run installs them); skipped without them.
MOGLOW_STUDY_SCREENSHOT=PATH saves a screenshot of the page, a video played and ready to rate
(how docs/study.png is made)."""

from __future__ import annotations

import json
import os
import shutil

import pytest
from study_takes import study_inputs
from test_studio_browser import browser  # noqa: F401  (the fixture)
from test_studio_browser import until as _until
from uvicorn_thread import free_port, serving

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


@pytest.fixture
def study(tmp_path):
    folder, port = make_study(tmp_path), free_port()
    with serving(create_study_app(folder), port, lifespan="off"):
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
    play = driver.find_element("id", "play")
    assert play.is_enabled() and play.text == "Play again" and all(b.is_enabled() for b in buttons)
    done = state["done"]
    if done == 2:  # replay once played: the video plays to its end again, the scale stays open
        play.click()
        until(driver, "window.study.plays === 2")
        assert all(b.is_enabled() for b in buttons)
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
    practice = {p["id"] for p in manifest["practice"]}
    shown = {**conditions, **{p["id"]: p["condition"] for p in manifest["practice"]}}
    assert manifest["training"] == sorted(practice) and not practice & set(conditions)
    for _rater, score_of in (("careful", lambda n: honest[shown[n["stimulus"]]]), ("careless", lambda n: 5)):
        browser.delete_all_cookies()
        browser.get(url)
        browser.execute_script("localStorage.clear()")
        browser.get(url)
        until(browser, "document.getElementById('intro-question').textContent")
        assert "How human-like" in browser.find_element("id", "intro-question").text
        browser.find_element("id", "start").click()
        until(browser, "window.study.state && window.study.state.next")
        assert browser.find_element("id", "progress").text == "Practice video 1 of 1"
        assert "not scored" in browser.find_element("id", "phase").text
        rated = [rate_one(browser, score_of) for _ in range(3)]
        # 1 practice video and 2 rated: the counter counts the 5 rated videos only
        assert browser.find_element("id", "progress").text == "Video 3 of 5"
        assert browser.find_element("id", "phase").text == ""
        browser.get(url)  # the tab closed and opened again at the study's address: resumes
        until(browser, "window.study.state && window.study.state.done === 3")
        while browser.execute_script("return window.study.state.next !== null"):
            rated.append(rate_one(browser, score_of))
        until(browser, "!document.getElementById('finished').hidden")
        assert browser.find_element("id", "rater-id").text == browser.execute_script("return window.study.state.rater")
        assert sorted(rated[1:]) == sorted(conditions) and bottom <= set(rated)
        assert rated[0] in practice and rated[0] not in rated[1:]  # the practice video is never rated
    analyse_study(folder)
    result = json.loads((folder / "analysis" / "analysis.json").read_text())
    assert result["raters"] == 2 and len(result["excluded_raters"]) == 1
    assert result["conditions"]["GT"]["mean"] == 4 and result["conditions"]["OTHER"]["mean"] == 3
    assert result["excluded_fraction"] == pytest.approx(0.5)


ON_SCREEN = """
const boxes = {};
for (const el of [...document.querySelectorAll('#scale button'), ...['low', 'high', 'play', 'question', 'progress']
    .map((id) => document.getElementById(id))]) {
  const r = el.getBoundingClientRect();
  boxes[el.id || 'score ' + el.textContent] = [r.left, r.top, r.right, r.bottom];
}
const v = document.getElementById('video').getBoundingClientRect();
return {boxes, width: innerWidth, height: innerHeight, scroll: document.scrollingElement.scrollHeight,
        video: v.height};
"""


def test_scale_and_anchors_on_screen_at_1000x900(study, browser):  # noqa: F811
    """The paper-sized portrait video, the 1-5 scale and its anchors all fit a 1000x900 window
    without scrolling, on a practice and on a rated video."""
    folder, url = study
    browser.set_window_size(1000, 900)
    browser.get(url)
    browser.execute_script("localStorage.clear()")
    browser.get(url)
    until(browser, "document.getElementById('intro-question').textContent")
    browser.find_element("id", "start").click()
    for _ in range(2):
        until(
            browser, "window.study.state && window.study.state.next && document.getElementById('video').readyState >= 1"
        )
        page = browser.execute_script(ON_SCREEN)
        assert page["scroll"] <= page["height"]  # nothing below the fold
        for name, (left, top, right, bottom) in page["boxes"].items():
            assert 0 <= left and right <= page["width"] and 0 <= top and bottom <= page["height"], (name, page)
        assert page["video"] > 0.5 * page["height"]  # the video takes what the controls leave
        assert browser.find_element("id", "low").text.startswith("1: not at all")
        rate_one(browser, lambda n: 3)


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
    with serving(app, port, lifespan="off"), serving(proxy, proxy_port, lifespan="off"):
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
