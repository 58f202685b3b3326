"""moglow studio end to end in a real headless browser (Debian's chromium driven by Selenium):
load the page, upload a WAV, set a style slider, generate two takes, see both play (the bones
move between two timeline positions, and while the audio plays), scrub, download a BVH.

Needs the bundled page (`make studio`), chromium and chromedriver (.ci/run installs them);
skipped without them. MOGLOW_STUDIO_SCREENSHOT=PATH saves a screenshot of the page there
(how docs/studio.png is made)."""

from __future__ import annotations

import os
import shutil
import time

import numpy as np
import pytest
from studio_app import saved_checkpoint, wav_bytes
from uvicorn_thread import serving

from moglow.motion.bvh import read_bvh
from moglow.studio import ModelCatalog, create_app
from moglow.studio.app import page_built
from moglow.studio.store import Workdir

pytestmark = pytest.mark.slow
CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")


@pytest.fixture
def server(tmp_path):
    if not page_built():
        pytest.skip("the studio page is not built (make studio)")
    checkpoints = [saved_checkpoint(tmp_path / "tiny.pt"), saved_checkpoint(tmp_path / "fbc.pt", "full", True)]
    app = create_app(ModelCatalog(checkpoints, threads=1), Workdir(tmp_path / "work"))
    with serving(app) as port:
        yield f"http://127.0.0.1:{port}/"


def chromium(tmp_path, *flags):
    """Headless chromium (Selenium) downloading into tmp_path/downloads, with more `flags`."""
    if not (CHROMIUM and DRIVER):
        pytest.skip("chromium and chromedriver are not installed (apt-get install chromium chromium-driver)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--window-size=1400,900",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--autoplay-policy=no-user-gesture-required",
        *flags,
    ):
        options.add_argument(flag)
    (tmp_path / "downloads").mkdir(exist_ok=True)
    options.add_experimental_option(
        "prefs", {"download.default_directory": str(tmp_path / "downloads"), "download.prompt_for_download": False}
    )
    return webdriver.Chrome(service=Service(DRIVER), options=options)


@pytest.fixture
def browser(tmp_path):
    driver = chromium(tmp_path)
    yield driver
    driver.quit()


@pytest.fixture
def microphone(tmp_path):
    """A browser whose microphone plays 6 s of the sample speech (looped), granted without asking."""
    wav = tmp_path / "microphone.wav"
    wav.write_bytes(wav_bytes(6.0))
    driver = chromium(
        tmp_path,
        "--use-fake-device-for-media-stream",
        "--use-fake-ui-for-media-stream",
        f"--use-file-for-fake-audio-capture={wav}",
    )
    yield driver
    driver.quit()


def until(driver, script, seconds=120.0):
    """The value of a JS expression once it is truthy."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = driver.execute_script(f"return {script}")
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"{script} stayed falsy; page error: {driver.find_element('id', 'error').text!r}")


def bones(driver, take):
    return np.array(driver.execute_script(f"return window.studio.viewer.bonePositions({take})"))


def pixels(driver) -> np.ndarray:
    """(H, W, 3) the 3D view's canvas as drawn now (its drawing buffer is preserved)."""
    import base64
    import io

    from PIL import Image

    url = driver.execute_script("return document.querySelector('#viewer canvas').toDataURL('image/png')")
    image = Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))).convert("RGB")
    return np.asarray(image, dtype=np.float64)


def test_studio_in_a_browser(server, browser, tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    wav = tmp_path / "speech.wav"
    wav.write_bytes(wav_bytes(3.0))
    browser.get(server)
    until(browser, "window.studio && window.studio.ready")
    assert browser.find_element(By.ID, "error").text == ""
    assert "upper body" in browser.find_element(By.ID, "model-info").text

    fake = tmp_path / "notes.wav"
    fake.write_text("these are notes, not audio\n" * 20)
    browser.find_element(By.ID, "wav-file").send_keys(str(fake))
    message = until(browser, "document.getElementById('error').textContent")
    assert message.startswith("notes.wav: ") and "Traceback" not in message  # the CLI's message, in the page

    browser.find_element(By.ID, "wav-file").send_keys(str(wav))
    until(browser, "window.studio.state.speech && window.studio.state.speech.waveform.length")
    assert browser.find_element(By.ID, "error").text == ""

    slider = browser.find_element(By.CSS_SELECTOR, "input.slider[data-channel=height]")
    slider.send_keys(Keys.END)  # the slider's top: 85 % + a quarter of the 5-95 % span
    assert browser.execute_script("return window.studio.state.style.height") == pytest.approx(15.0)

    browser.find_element(By.ID, "takes").clear()
    browser.find_element(By.ID, "takes").send_keys("2")
    browser.find_element(By.ID, "generate").click()
    until(browser, "window.studio.state.generation && window.studio.viewer.takes.length === 2")
    generation = browser.execute_script("return window.studio.state.generation")
    assert set(generation["requested"]["height"]) == {15.0} and len(generation["realised"]) == 2

    scrub = browser.find_element(By.ID, "scrub")
    poses = {}
    for t in (0.5, 2.0):
        browser.execute_script(
            "arguments[0].value = arguments[1]; arguments[0].dispatchEvent(new Event('input'))", scrub, t
        )
        assert browser.find_element(By.ID, "time").text == f"{t:.2f} s"
        poses[t] = [bones(browser, 0), bones(browser, 1)]
    for take in (0, 1):
        assert np.abs(poses[0.5][take] - poses[2.0][take]).max() > 0.1  # cm: each take moves on the timeline
    assert np.abs(poses[2.0][0] - poses[2.0][1]).max() > 0.1  # two different takes

    # Paused: orbiting redraws the view, and so does resizing the window (it used to stay blank).
    canvas = browser.find_element(By.CSS_SELECTOR, "#viewer canvas")
    before = pixels(browser)
    ActionChains(browser).move_to_element(canvas).click_and_hold().move_by_offset(120, 0).release().perform()
    until(browser, "window.studio.audio.paused")
    assert np.abs(pixels(browser) - before).max() > 50  # the figures moved on screen, without Play
    browser.set_window_size(1100, 800)
    until(browser, f"document.querySelector('#viewer canvas').width !== {before.shape[1]}")
    resized = pixels(browser)
    assert resized.std() > 5 and resized.shape != before.shape  # drawn at the new size, not blank
    browser.set_window_size(1400, 900)

    browser.execute_script("arguments[0].value = 0; arguments[0].dispatchEvent(new Event('input'))", scrub)
    start = bones(browser, 1)
    browser.find_element(By.ID, "play").click()
    until(browser, "window.studio.audio.currentTime > 0.8", seconds=20)
    assert np.abs(bones(browser, 1) - start).max() > 0.1  # playing with the audio moves the bones
    browser.find_element(By.ID, "play").click()
    until(browser, "window.studio.audio.paused", seconds=5)

    browser.find_element(By.ID, "loop-start").clear()
    browser.find_element(By.ID, "loop-start").send_keys("0.2")
    browser.find_element(By.ID, "loop-end").clear()
    browser.find_element(By.ID, "loop-end").send_keys("0.7")
    browser.find_element(By.ID, "loop").click()
    browser.find_element(By.ID, "play").click()
    until(browser, "window.studio.audio.currentTime > 0.5", seconds=20)
    times = []
    for _ in range(15):  # 1.5 s of playing: more than two turns of the loop
        times.append(browser.execute_script("return window.studio.audio.currentTime"))
        time.sleep(0.1)
    browser.find_element(By.ID, "play").click()
    # within the loop (unlooped it would reach 2 s), wrapping back at least once; the wrap may lag
    # a loaded machine's frame by a few hundred ms
    assert 0.15 < min(times) and max(times) < 0.95 and any(b < a for a, b in zip(times, times[1:]))

    if os.environ.get("MOGLOW_STUDIO_SCREENSHOT"):
        browser.save_screenshot(os.environ["MOGLOW_STUDIO_SCREENSHOT"])

    browser.find_element(By.CSS_SELECTOR, ".generation a.bvh").click()
    deadline = time.monotonic() + 20
    while not list((tmp_path / "downloads").glob("*.bvh")) and time.monotonic() < deadline:
        time.sleep(0.1)
    (downloaded,) = (tmp_path / "downloads").glob("*.bvh")
    motion = read_bvh(downloaded)
    assert motion.num_frames == 60 and motion.fps == 20.0

    browser.find_element(By.CSS_SELECTOR, ".generation a.glb").click()  # the take for engines: glTF binary
    deadline = time.monotonic() + 30
    while not list((tmp_path / "downloads").glob("*.glb")) and time.monotonic() < deadline:
        time.sleep(0.1)
    (glb,) = (tmp_path / "downloads").glob("*.glb")
    assert glb.read_bytes()[:4] == b"glTF"


def test_live_view_gestures_as_the_microphone_speaks(server, microphone):
    """The live view: the fake microphone's speech goes to /api/live, the figure moves with the
    frames that come back, about 20 of them a second, a style slider acts while it runs, and Stop
    ends the stream cleanly (every frame, the end message, close code 1000)."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    browser = microphone
    browser.get(server)
    until(browser, "window.studio && window.studio.ready")
    browser.find_element(By.ID, "live-mic").click()
    until(browser, "window.studio.state.live && window.studio.state.live.frames >= 5", seconds=60)
    assert browser.find_element(By.ID, "error").text == ""
    assert browser.execute_script("return window.studio.viewer.takes.length") == 1
    first, image = bones(browser, 0), pixels(browser)
    start = browser.execute_script("return window.studio.state.live.frames")
    time.sleep(1.0)
    browser.find_element(By.CSS_SELECTOR, "input.slider[data-channel=height]").send_keys(Keys.END)  # live style
    until(browser, f"window.studio.state.live.frames >= {start + 100}", seconds=60)  # 5 s: several 1 s windows
    assert np.abs(bones(browser, 0) - first).max() > 0.1  # cm: the figure gestures
    assert np.abs(pixels(browser) - image).max() > 50  # and is drawn moving
    stats = browser.execute_script("return window.studio.state.live")
    assert stats["styles"] >= 1 and stats["close"] is None  # the style update was taken, the stream goes on

    browser.find_element(By.ID, "live-stop").click()
    stats = until(browser, "window.studio.state.live.close && window.studio.state.live", seconds=60)
    assert stats["close"]["code"] == 1000 and stats["error"] is None
    assert stats["ended"]["frames"] == stats["frames"] and stats["indices"] == list(range(stats["frames"]))
    assert "ended" in browser.find_element(By.ID, "live-status").text
    assert not browser.find_element(By.ID, "live-mic").get_attribute("disabled")

    # The rate: frames arrive as the speech is spoken, 20 a second (the model's rate). Measured
    # over the steady part (after the first frames, before Stop), in windows of 1 s, so that a
    # pause of the loaded machine in one window does not decide it: the median window holds 20.
    arrivals = np.array(stats["arrivals"][5:]) / 1000.0
    steady = arrivals[arrivals < arrivals[0] + np.floor(arrivals[-1] - arrivals[0] - 0.5)]
    windows = np.histogram(steady, bins=np.arange(steady[0], steady[-1], 1.0))[0]
    assert len(windows) >= 2 and 17 <= np.median(windows) <= 23, windows
    assert 15 <= (len(steady) - 1) / (steady[-1] - steady[0]) <= 25


def api(server, method, path, body=None, **params):
    """The studio's JSON answer (as a script calls it: no Origin)."""
    import httpx

    if isinstance(body, bytes):
        answer = httpx.request(method, server + path.lstrip("/"), content=body, params=params, timeout=60)
    else:
        answer = httpx.request(method, server + path.lstrip("/"), json=body, params=params, timeout=60)
    assert answer.status_code < 300, answer.text
    return answer.json()


def generated(server, request) -> str:
    job = api(server, "POST", "/api/generate", request)
    deadline = time.monotonic() + 300
    while job["status"] not in ("done", "failed") and time.monotonic() < deadline:
        time.sleep(0.2)
        job = api(server, "GET", f"/api/jobs/{job['id']}")
    assert job["status"] == "done", job
    return job["result"]["generation"]


def plot_ink(driver, top, bottom, left):
    """Drawn (non-transparent) pixels of the plot canvas in CSS rows [top, bottom) right of CSS x `left`,
    leaving out the playhead."""
    return driver.execute_script(
        """const [top, bottom, left] = arguments; const c = document.getElementById('plot');
        const r = c.width / c.clientWidth, g = c.getContext('2d'), x0 = Math.ceil(left * r), y0 = Math.ceil(top * r);
        const data = g.getImageData(x0, y0, c.width - x0, Math.max(1, Math.floor(bottom * r) - y0)).data;
        const skip = window.studio.plot.playhead * r; let ink = 0;
        for (let i = 0; i < data.length; i += 4) { const x = x0 + (i / 4) % (c.width - x0); if (Math.abs(x - skip) > 4 * r && data[i + 3] > 0) ink++; }
        return ink;""",
        top,
        bottom,
        left,
    )


def test_views_figures_labels_plot_and_watch(server, browser, tmp_path):
    """Issue 24's studio items: reopening shows the latest generation; a solid figure (capsules,
    a head, thin fingers) whose lowest point rests on the floor; each take's label under it; the
    plot's title clear of its lines, y-axis values, text at its size at a narrow width; Watch on
    an older generation brings back its model and speech; the camera follows an FB-C walk."""
    from selenium.webdriver.common.by import By

    a = api(server, "POST", "/api/speech", wav_bytes(3.0), name="walk.wav")
    b = api(server, "POST", "/api/speech", wav_bytes(2.0), name="talk.wav")
    walk = [[0.0, 0, 0, 0], [3.0, 0, 400, 0]]  # 4 m towards the camera (+z)
    old = generated(server, {"model": "m1", "speech": a["id"], "takes": 2, "root": {"points": walk}})
    new = generated(server, {"model": "m0", "speech": b["id"], "takes": 2, "style": {"height": 8.0}})

    browser.get(server)
    until(browser, "window.studio && window.studio.ready")
    assert browser.find_element(By.ID, "error").text == ""
    state = browser.execute_script("return {g: window.studio.state.generation.id, s: window.studio.state.speech.id}")
    assert state == {"g": new, "s": b["id"]}  # reopening shows the latest generation, its speech and waveform
    assert browser.execute_script("return window.studio.viewer.takes.length") == 2

    # The figure: capsules for trunk and arms, a head above the shoulders (this skeleton has no Head joint), hands.
    parts = browser.execute_script("return window.studio.viewer.figureParts(0)")
    scale = browser.execute_script("return window.studio.viewer.takes[0].figure.scale")
    assert {"torso", "arm", "head", "hand"} <= {p["kind"] for p in parts}, parts
    head = [p for p in parts if p["kind"] == "head"]
    assert len(head) == 1 and head[0]["name"] == "Spine3"

    # On the floor: over the take, the lowest joint is just above the floor (a capsule's radius), never below.
    floor = browser.execute_script("return window.studio.viewer.floorY")
    lowest = []
    for t in np.linspace(0, 2.0, 9):
        browser.execute_script("window.studio.seek(arguments[0])", float(t))
        lowest.append(min(bones(browser, k)[:, 1].min() for k in (0, 1)))
    assert 0 <= min(lowest) - floor <= 0.3 * scale, (min(lowest), floor, scale)

    # Labels under each figure: centred on its root on screen, below its hips.
    browser.execute_script("window.studio.seek(1.0)")
    view = browser.find_element(By.ID, "viewer").rect
    for k in (0, 1):
        label = browser.find_elements(By.CSS_SELECTOR, "#labels .take-label")[k]
        assert label.text == f"take {k} · seed {k}"
        root = browser.execute_script(f"return window.studio.viewer.screenPositions({k})[0]")
        box = label.rect
        assert abs(box["x"] + box["width"] / 2 - view["x"] - root[0]) < 15
        assert box["y"] - view["y"] > root[1]

    # The plot: y-axis values, nothing drawn through the title, text at its size when narrow.
    layout = browser.execute_script("return window.studio.plot")
    (band,) = layout["bands"]
    assert band["ticks"][0] <= 8.0 <= band["ticks"][-1] and len(band["ticks"]) == 3
    assert plot_ink(browser, band["title"][0], band["title"][1] - 1, layout["axis"] + band["titleWidth"] + 4) == 0
    assert plot_ink(browser, band["plot"][0], band["plot"][1], layout["axis"]) > 0  # the lines are there
    browser.set_window_size(760, 900)
    until(browser, "window.studio.plot.width < 500")
    layout = browser.execute_script("return window.studio.plot")
    ratio = browser.execute_script("return window.devicePixelRatio")
    assert layout["ratio"] == pytest.approx(ratio, rel=0.02)  # 11 px text stays 11 px (was scaled to a third)
    browser.set_window_size(1400, 900)

    # Watch on the older generation: its model and speech come back in their panels.
    browser.find_element(By.CSS_SELECTOR, f".generation[data-id='{old}'] button.load").click()
    until(browser, f"window.studio.state.generation.id === '{old}' && window.studio.state.speech.id === '{a['id']}'")
    assert browser.find_element(By.ID, "model").get_attribute("value") == "m1"
    assert "full body" in browser.find_element(By.ID, "model-info").text
    assert browser.find_element(By.ID, "speech").get_attribute("value") == a["id"]

    # The full skeleton's figure: legs, feet, a head, and each finger bone a thin capsule, not a ball.
    parts = browser.execute_script("return window.studio.viewer.figureParts(0)")
    kinds = {p["kind"] for p in parts}
    assert {"torso", "arm", "leg", "foot", "head", "finger", "palm"} <= kinds, kinds
    head = max(p["radius"] for p in parts if p["kind"] == "head")
    assert max(p["radius"] for p in parts if p["kind"] in ("finger", "palm")) < 0.2 * head
    assert len([p for p in parts if p["kind"] == "finger"]) >= 20
    assert "hand" not in kinds  # fingers drawn: no blob

    # The camera follows the walk: every joint of both takes on screen at its start and its end.
    view = browser.find_element(By.ID, "viewer").rect
    for t in (0.0, 1.5, 2.95):
        browser.execute_script("window.studio.seek(arguments[0])", t)
        for k in (0, 1):
            screen = np.array(browser.execute_script(f"return window.studio.viewer.screenPositions({k})"))
            assert (screen[:, 0] > 0).all() and (screen[:, 0] < view["width"]).all(), (t, k)
            assert (screen[:, 1] > 0).all() and (screen[:, 1] < view["height"]).all() and (screen[:, 2] < 1).all()
    if os.environ.get("MOGLOW_STUDIO_SCREENSHOT"):
        browser.save_screenshot(os.environ["MOGLOW_STUDIO_SCREENSHOT"].replace(".png", "-fbc.png"))
