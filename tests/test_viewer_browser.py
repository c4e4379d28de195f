"""End-to-end tests of the viewer page in a real headless Chromium (Selenium).

A uvicorn server runs in a background thread on a free 127.0.0.1 port; the
page is driven with real pointer and keyboard input.  Screenshots go to
``test-artifacts/`` (git-ignored).

Needs Debian's ``chromium`` and ``chromium-driver`` (``.ci/browser-setup.sh``)
and pip's ``selenium``.  Without them these tests skip, except under CI
(``CI`` set), where they fail with a message saying what is missing.
"""

from __future__ import annotations

import base64
import io
import json
import math
import os
import shutil
import tempfile
import time
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from rangeloc import load_workspace
from rangeloc.viewer import create_app
from rangeloc.viewer.app import LOOPBACK_HOSTS
from rangeloc.viewer.server import ViewerServer

pytestmark = [pytest.mark.browser, pytest.mark.filterwarnings("ignore::DeprecationWarning")]

# Debian's packages; the variables let a developer point elsewhere.
CHROMIUM = os.environ.get("RANGELOC_CHROMIUM", "/usr/bin/chromium")
CHROMEDRIVER = os.environ.get("RANGELOC_CHROMEDRIVER", "/usr/bin/chromedriver")
ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-quic",
    "--no-first-run",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--window-size=1400,900",
]
# Selenium must not try to download a driver or a browser (there is no network).
os.environ.setdefault("SE_OFFLINE", "true")


def _missing() -> str | None:
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not os.path.exists(p)]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("the selenium Python package")
    if not missing:
        return None
    return (
        f"browser tests need {', '.join(missing)}: run `bash .ci/browser-setup.sh` "
        "(apt-get install chromium chromium-driver) and `pip install -e .[test]`"
    )


MISSING = _missing()


def require_browser() -> None:
    """Fail under CI, skip elsewhere, when Chromium or Selenium is missing."""
    if MISSING is None:
        return
    if os.environ.get("CI"):
        pytest.fail(MISSING, pytrace=False)
    pytest.skip(MISSING)


@pytest.fixture(scope="module")
def ws(maps_dir):
    return load_workspace(maps_dir / "paper" / "square5.geojson")


@pytest.fixture(scope="module")
def server(ws, maps_dir):
    if MISSING:
        yield None
        return
    srv = ViewerServer(
        create_app(ws, maps_dir / "paper" / "square5.geojson", allowed_hosts=LOOPBACK_HOSTS), "127.0.0.1", 0
    ).start()
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def driver():
    if MISSING:
        yield None
        return
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="rangeloc-chromium-")
    downloads = tempfile.mkdtemp(prefix="rangeloc-downloads-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--user-data-dir={profile}")
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    opts.add_experimental_option(
        "prefs", {"download.default_directory": downloads, "download.prompt_for_download": False}
    )
    drv = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    drv.set_script_timeout(20)
    drv.downloads = Path(downloads)
    yield drv
    drv.quit()
    shutil.rmtree(profile, ignore_errors=True)
    shutil.rmtree(downloads, ignore_errors=True)


@pytest.fixture
def page(driver, server):
    """The viewer freshly loaded and idle (its console and network logs cleared first).

    None without a browser: each test then calls :func:`require_browser` itself,
    so that under CI it is reported as failed rather than as a setup error.
    """
    if MISSING:
        return None
    driver.get("about:blank")
    driver.get_log("browser")
    driver.get_log("performance")
    driver.get(server.url)
    wait_idle(driver)
    return driver


# ---------------------------------------------------------------------- helpers
def wait_idle(driver, after_seq: int | None = None, timeout: float = 15.0) -> int:
    """Wait until the page has no query pending (and, if given, has redrawn since `after_seq`)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        state = driver.execute_script(
            "return window.rangeloc ? [window.rangeloc.idle(), window.rangeloc.state.seq] : [false, -1]"
        )
        if state[0] and (after_seq is None or state[1] > after_seq):
            return state[1]
        time.sleep(0.03)
    raise AssertionError(f"the page did not settle within {timeout} s (status: {status_text(driver)!r})")


def seq(driver) -> int:
    return driver.execute_script("return window.rangeloc.state.seq")


def status_text(driver) -> str:
    return driver.execute_script("return document.getElementById('status').textContent")


def drawn_loci(driver) -> list[dict]:
    return driver.execute_script(
        """return [...document.querySelectorAll('#loci-layer g.locus')].map((g) => ({
            index: +g.dataset.index, kind: g.dataset.kind, edges: g.dataset.edges,
            lo: g.dataset.thetaLo === undefined ? null : +g.dataset.thetaLo,
            hi: g.dataset.thetaHi === undefined ? null : +g.dataset.thetaHi,
            theta: g.dataset.theta === undefined ? null : +g.dataset.theta,
            d: (g.querySelector('.curve') || {}).getAttribute ? g.querySelector('.curve').getAttribute('d') : null}))"""
    )


def api(server, path: str, body: dict | None = None):
    import httpx

    url = server.url + path.lstrip("/")
    return httpx.get(url, timeout=20) if body is None else httpx.post(url, json=body, timeout=20)


def assert_matches_api(driver, server) -> dict:
    """The drawn loci are exactly the API's answer to the page's current query."""
    body = driver.execute_script("return window.rangeloc.locateBody()")
    r = api(server, "/api/locate", body)
    drawn = drawn_loci(driver)
    if r.status_code != 200:
        assert drawn == []
        assert r.json()["error"] in status_text(driver)
        return {"loci": [], "error": r.json()["error"], "body": body}
    loci = r.json()["loci"]
    assert len(drawn) == len(loci) > 0
    for g, l in zip(drawn, loci):
        assert g["kind"] == l["kind"]
        assert g["edges"] == ",".join(map(str, l["edges"]))
        if l["kind"] == "arc":
            assert (g["lo"], g["hi"]) == (l["theta"][0], l["theta"][1])
        else:
            assert g["theta"] == l["theta"]
    return {**r.json(), "body": body}


def assert_only_local_requests(driver, server) -> list[str]:
    """Every request the page made went to the viewer's own 127.0.0.1 origin."""
    origin = server.url.rstrip("/")
    urls = []
    for entry in driver.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg["method"] == "Network.requestWillBeSent":
            urls.append(msg["params"]["request"]["url"])
    assert urls, "no network activity was recorded"
    foreign = [u for u in urls if not (u.startswith(origin + "/") or u.startswith(("data:", "blob:" + origin)))]
    assert not foreign, foreign
    assert origin.startswith("http://127.0.0.1:")
    return urls


def console_problems(driver, allow=()) -> list[dict]:
    return [
        e
        for e in driver.get_log("browser")
        if e["level"] in ("SEVERE", "WARNING") and not any(a in e["message"] for a in allow)
    ]


def screenshot(driver, name: str) -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    driver.save_screenshot(str(path))
    assert path.stat().st_size > 10_000
    return path


def to_screen(driver, x: float, y: float) -> tuple[float, float]:
    return tuple(driver.execute_script("return window.rangeloc.toScreen(arguments[0], arguments[1])", x, y))


def move_mouse_to(driver, sx: float, sy: float):
    """ActionChains that moves the pointer to viewport point (sx, sy)."""
    from selenium.webdriver.common.action_chains import ActionChains

    chain = ActionChains(driver, duration=50)
    chain.w3c_actions.pointer_action.move_to_location(int(round(sx)), int(round(sy)))
    return chain


def pose_on_locus(locus: dict, pose, tol=1e-7) -> bool:
    x, y, th = pose
    th %= 2 * math.pi
    if locus["kind"] == "arc":
        lo, hi = locus["theta"]
        t = lo + (th - lo) % (2 * math.pi)
        if t > hi + 1e-9:
            return False
        c, (u, v) = np.array(locus["center"]), np.array(locus["basis"])
        p = c + math.cos(t) * u + math.sin(t) * v
        return math.hypot(p[0] - x, p[1] - y) < tol
    if abs(math.sin((th - locus["theta"]) / 2)) > 1e-7:
        return False
    if locus["kind"] == "point":
        return math.dist(locus["position"], (x, y)) < tol
    a, b = np.array(locus["start"]), np.array(locus["end"])
    d = b - a
    s = min(1.0, max(0.0, float(np.dot([x, y] - a, d) / np.dot(d, d))))
    return math.dist(a + s * d, (x, y)) < tol


def robot_pose(driver) -> tuple[float, float, float]:
    g = driver.find_element("id", "robot")
    return float(g.get_attribute("data-x")), float(g.get_attribute("data-y")), math.radians(
        float(g.get_attribute("data-theta-deg"))
    )


def check_geojson(gj: dict, result: dict) -> None:
    """One feature per locus, arcs as LineStrings whose vertices lie on the locus's ellipse."""
    assert gj["type"] == "FeatureCollection"
    assert len(gj["features"]) == len(result["loci"])
    for f, l in zip(gj["features"], result["loci"]):
        assert f["geometry"]["type"] == ("Point" if l["kind"] == "point" else "LineString")
        if l["kind"] == "arc":
            coords = np.array(f["geometry"]["coordinates"])
            assert len(coords) >= 2
            A, B, C, D, E, F = l["conic"]
            x, y = coords[:, 0], coords[:, 1]
            assert np.max(np.abs(A * x * x + B * x * y + C * y * y + D * x + E * y + F)) < 1e-6


# ---------------------------------------------------------------------- tests
def test_page_loads_cleanly_and_draws_the_api_answer(page, server, ws):
    require_browser()
    assert console_problems(page) == []
    urls = assert_only_local_requests(page, server)
    assert any(u.endswith("/api/map") for u in urls) and any(u.endswith("/api/locate") for u in urls)
    assert page.execute_script("return document.body.dataset.state") == "ready"
    assert page.execute_script("return document.querySelectorAll('#edges line').length") == ws.n_edges
    result = assert_matches_api(page, server)
    # The robot's own readings are the query, and the robot lies on a drawn locus.
    assert page.find_element("id", "follow").is_selected()
    readings = json.loads(page.find_element("id", "robot-readings").get_attribute("data-values"))
    assert [result["body"]["d1"], result["body"]["d2"]] == readings
    assert page.find_element("id", "robot-check").text.startswith("yes")
    assert any(pose_on_locus(l, robot_pose(page)) for l in result["loci"])
    assert " ms" in status_text(page) and "loci" in status_text(page)
    screenshot(page, "viewer-map")


def test_slider_moves_the_loci(page, server):
    require_browser()
    from selenium.webdriver.common.keys import Keys

    before = drawn_loci(page)
    d1_before = page.execute_script("return window.rangeloc.state.params.d1")
    step = float(page.find_element("id", "d1").get_attribute("step"))
    s0 = seq(page)
    slider = page.find_element("id", "d1")
    slider.click()  # focus (and jump to where the click lands)
    slider.send_keys(Keys.ARROW_RIGHT * 8)
    wait_idle(page, after_seq=s0)
    time.sleep(0.1)
    wait_idle(page)
    d1_after = page.execute_script("return window.rangeloc.state.params.d1")
    assert d1_after != d1_before
    assert float(page.find_element("id", "d1-num").get_attribute("value")) == pytest.approx(d1_after, abs=1e-4)
    assert abs(float(slider.get_attribute("value")) - d1_after) < step / 2 + 1e-12
    # Setting a reading by hand detaches it from the robot.
    assert not page.find_element("id", "follow").is_selected()
    after = drawn_loci(page)
    assert [l["d"] for l in after] != [l["d"] for l in before]
    result = assert_matches_api(page, server)
    assert result["body"]["d1"] == d1_after
    assert page.find_element("id", "robot-check").text == "no: readings changed"
    # Typing a number works too.
    num = page.find_element("id", "d2-num")
    s0 = seq(page)
    num.clear()
    num.send_keys("1.25")
    wait_idle(page, after_seq=s0)
    wait_idle(page)
    assert page.execute_script("return window.rangeloc.state.params.d2") == 1.25
    assert_matches_api(page, server)
    assert console_problems(page) == []
    assert_only_local_requests(page, server)


def test_dragging_the_robot_simulates_its_readings(page, server, ws):
    require_browser()
    x0, y0, th0 = robot_pose(page)
    sx, sy = to_screen(page, x0, y0)
    s0 = seq(page)
    (
        move_mouse_to(page, sx, sy)
        .click_and_hold()
        .move_by_offset(20, -10)
        .move_by_offset(25, -20)
        .move_by_offset(15, -10)
        .release()
        .perform()
    )
    wait_idle(page, after_seq=s0)
    time.sleep(0.1)
    wait_idle(page)
    x1, y1, th1 = robot_pose(page)
    k = page.execute_script("return window.rangeloc.state.view.k")
    assert x1 - x0 == pytest.approx(60 / k, abs=2 / k)
    assert y1 - y0 == pytest.approx(40 / k, abs=2 / k)
    assert th1 == pytest.approx(th0)
    assert ws.contains([x1, y1])
    sim = api(server, "/api/simulate", {"alpha": 90, "pose": [x1, y1, math.degrees(th1)]}).json()
    shown = json.loads(page.find_element("id", "robot-readings").get_attribute("data-values"))
    np.testing.assert_allclose(shown, sim["readings"], rtol=0, atol=1e-12)
    text = page.find_element("id", "robot-readings").text
    assert text == f"{sim['readings'][0]:.4f} · {sim['readings'][1]:.4f} m"
    result = assert_matches_api(page, server)
    assert result["body"]["d1"] == sim["readings"][0] and result["body"]["d2"] == sim["readings"][1]
    assert any(pose_on_locus(l, (x1, y1, th1)) for l in result["loci"])
    assert page.find_element("id", "robot-check").text.startswith("yes")

    # Turn it by its handle: a quarter turn counter-clockwise around the robot.
    hx, hy = to_screen(page, x1 + 34 / k * math.cos(th1), y1 + 34 / k * math.sin(th1))
    cx, cy = to_screen(page, x1, y1)
    target = (cx + 34 * math.cos(th1 + math.pi / 2), cy - 34 * math.sin(th1 + math.pi / 2))
    s0 = seq(page)
    chain = move_mouse_to(page, hx, hy).click_and_hold()
    chain.w3c_actions.pointer_action.move_to_location(int(round(target[0])), int(round(target[1])))
    chain.release().perform()
    wait_idle(page, after_seq=s0)
    time.sleep(0.1)
    wait_idle(page)
    x2, y2, th2 = robot_pose(page)
    assert (x2, y2) == (x1, y1)
    assert math.cos(th2 - (th1 + math.pi / 2)) > math.cos(math.radians(3))
    result = assert_matches_api(page, server)
    assert any(pose_on_locus(l, (x2, y2, th2)) for l in result["loci"])
    screenshot(page, "viewer-robot-dragged")
    assert console_problems(page) == []
    assert_only_local_requests(page, server)


def test_hover_and_click_show_a_witness(page, server):
    require_browser()
    result = assert_matches_api(page, server)
    rx, ry, _ = robot_pose(page)
    # An arc whose midpoint is away from the robot and not covered by another locus.
    best = None
    for i, l in enumerate(result["loci"]):
        if l["kind"] != "arc":
            continue
        t = 0.5 * (l["theta"][0] + l["theta"][1])
        p = np.array(l["center"]) + math.cos(t) * np.array(l["basis"][0]) + math.sin(t) * np.array(l["basis"][1])
        if math.dist(p, (rx, ry)) < 0.5:
            continue
        sx, sy = to_screen(page, *p)
        on_top = page.execute_script(
            "const e = document.elementFromPoint(arguments[0], arguments[1]);"
            "const g = e && e.closest('g.locus'); return g ? +g.dataset.index : null",
            sx,
            sy,
        )
        if on_top == i:
            best = (i, p, sx, sy)
            break
    assert best is not None
    i, p, sx, sy = best
    move_mouse_to(page, sx, sy).perform()
    time.sleep(0.2)
    n_lines = page.execute_script("return document.querySelectorAll('#witness-layer line').length")
    assert n_lines == len(result["query"]["beams"])
    info = page.find_element("id", "info").text
    edges = ", ".join(map(str, result["loci"][i]["edges"]))
    assert f"#{i}" in info and edges in info and "θ range" in info
    tip = page.find_element("id", "tooltip")
    assert tip.is_displayed() and f"edges {edges}" in tip.text
    # The witness hits lie on the locus's two edges.
    hits = page.execute_script(
        "return [...document.querySelectorAll('#witness-layer circle:not(.sensor)')].map(c => [+c.getAttribute('cx'), +c.getAttribute('cy')])"
    )
    segs = page.execute_script("return window.rangeloc.state.map.segments")
    for h, e in zip(hits, result["loci"][i]["edges"]):
        a, b = np.array(segs[e][:2]), np.array(segs[e][2:])
        assert abs(np.cross(b - a, np.array(h) - a)) / np.linalg.norm(b - a) < 1e-9
    screenshot(page, "viewer-hover")
    # Click pins it; moving away keeps it.
    move_mouse_to(page, sx, sy).click().perform()
    assert page.find_element("id", "info").get_attribute("data-index") == str(i)
    move_mouse_to(page, 5, 5).perform()
    time.sleep(0.1)
    assert page.find_element("id", "info").get_attribute("data-index") == str(i)
    assert page.execute_script("return document.querySelectorAll('#witness-layer line').length") == n_lines
    assert page.find_element("id", "from-locus").is_enabled()
    assert console_problems(page) == []


def test_third_reading(page, server):
    require_browser()
    s0 = seq(page)
    page.find_element("id", "third").click()
    assert page.find_element("id", "alpha2").is_displayed() and page.find_element("id", "d3").is_displayed()
    wait_idle(page, after_seq=s0)
    time.sleep(0.1)
    wait_idle(page)
    body = page.execute_script("return window.rangeloc.locateBody()")
    assert body["alpha2"] == 90 and "d3" in body
    readings = json.loads(page.find_element("id", "robot-readings").get_attribute("data-values"))
    assert len(readings) == 3 and readings == [body["d1"], body["d2"], body["d3"]]
    result = assert_matches_api(page, server)
    if "error" in result:  # three-reading support not in this build: a clear message, nothing drawn
        assert page.find_element("id", "status").get_attribute("class") == "status error"
    else:
        assert {"point"} <= {l["kind"] for l in result["loci"]}
        assert any(pose_on_locus(l, robot_pose(page), tol=1e-6) for l in result["loci"])
        assert page.find_element("id", "robot-check").text.startswith("yes")
        n_points = page.execute_script("return document.querySelectorAll('#loci-layer g.locus[data-kind=point]').length")
        assert n_points == sum(l["kind"] == "point" for l in result["loci"])
    screenshot(page, "viewer-three-readings")
    # A 422 shows up in the console as a failed resource; nothing else may.
    assert console_problems(page, allow=("status of 422",)) == []


def test_local_two_wall_view(page, server):
    require_browser()
    s0 = seq(page)
    page.find_element("id", "tab-local").click()
    wait_idle(page, after_seq=s0)
    assert page.execute_script("return document.body.dataset.view") == "local"
    senses = page.execute_script(
        "return [...document.querySelectorAll('#local-layer path.ellipse')].map(p => [p.dataset.sense, p.getAttribute('stroke-dasharray')])"
    )
    assert senses == [["actual", None], ["mirror", "9 7"]]
    assert page.execute_script("return document.querySelectorAll('#local-layer line.wall').length") == 2
    assert not page.find_element("id", "robot-box").is_displayed()
    assert page.find_element("id", "beta").is_displayed()
    body = page.execute_script("return window.rangeloc.localBody()")
    expected = api(server, "/api/local", body).json()
    assert page.execute_script("return window.rangeloc.state.local") == expected
    d_before = page.execute_script("return document.querySelector('#local-layer path.ellipse').getAttribute('d')")
    screenshot(page, "viewer-local")
    from selenium.webdriver.common.keys import Keys

    s0 = seq(page)
    beta = page.find_element("id", "beta")
    beta.send_keys(Keys.ARROW_LEFT * 50)
    wait_idle(page, after_seq=s0)
    time.sleep(0.1)
    wait_idle(page)
    body2 = page.execute_script("return window.rangeloc.localBody()")
    assert body2["wall_angle_deg"] == pytest.approx(body["wall_angle_deg"] - 5.0, abs=1e-9)
    assert page.execute_script("return window.rangeloc.state.local") == api(server, "/api/local", body2).json()
    d_after = page.execute_script("return document.querySelector('#local-layer path.ellipse').getAttribute('d')")
    assert d_after != d_before
    # The readings drive the local view too.
    s0 = seq(page)
    num = page.find_element("id", "d1-num")
    num.clear()
    num.send_keys("0.9")
    wait_idle(page, after_seq=s0)
    wait_idle(page)
    body3 = page.execute_script("return window.rangeloc.localBody()")
    assert body3["d1"] == 0.9
    assert page.execute_script("return window.rangeloc.state.local") == api(server, "/api/local", body3).json()
    # Back to the map: the loci for the new reading.
    s0 = seq(page)
    page.find_element("id", "tab-map").click()
    wait_idle(page, after_seq=s0)
    assert page.execute_script("return document.body.dataset.view") == "map"
    assert page.find_element("id", "robot-box").is_displayed()
    assert assert_matches_api(page, server)["body"]["d1"] == 0.9
    assert console_problems(page) == []
    assert_only_local_requests(page, server)


def test_pan_and_zoom(page):
    require_browser()
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.actions.wheel_input import ScrollOrigin

    view0 = page.execute_script("return {...window.rangeloc.state.view}")
    svg = page.find_element("id", "view")
    ActionChains(page).scroll_from_origin(ScrollOrigin.from_element(svg, 0, 0), 0, -300).perform()
    time.sleep(0.2)
    view1 = page.execute_script("return {...window.rangeloc.state.view}")
    assert view1["k"] > view0["k"] * 1.2
    # Pan by dragging the background near the top-left corner (outside the map).
    move_mouse_to(page, 345, 70).click_and_hold().move_by_offset(100, 50).release().perform()
    view2 = page.execute_script("return {...window.rangeloc.state.view}")
    assert view2["cx"] == pytest.approx(view1["cx"] - 100 / view1["k"], rel=1e-6, abs=1e-9)
    assert view2["cy"] == pytest.approx(view1["cy"] + 50 / view1["k"], rel=1e-6, abs=1e-9)
    page.find_element("id", "zoom-fit").click()
    view3 = page.execute_script("return {...window.rangeloc.state.view}")
    assert view3["k"] == pytest.approx(view0["k"]) and view3["cx"] == pytest.approx(view0["cx"])
    assert console_problems(page) == []


def test_exports(page, server):
    require_browser()
    result = assert_matches_api(page, server)
    script = (
        "const done = arguments[arguments.length - 1];"
        "Promise.resolve().then(() => window.rangeloc.exports[arguments[0]]()).then(done, (e) => done('ERROR ' + e));"
    )

    def export(kind):
        out = page.execute_async_script(script, kind)
        assert not str(out).startswith("ERROR"), out
        return out

    data = json.loads(export("json"))
    assert data["format"] == "rangeloc-loci/1" and data["loci"] == result["loci"]

    # Through the server's exporter when it has one, and the page's own converter.
    served = json.loads(export("geojson"))
    own = page.execute_script("return window.rangeloc.exports.lociToGeoJSON(window.rangeloc.state.result)")
    for gj in (served, own):
        check_geojson(gj, result)
    assert served["rangeloc"]["query"] == own["rangeloc"]["query"] == result["query"]

    svg_text = export("svg")
    root = ET.fromstring(svg_text.split("?>", 1)[1])
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    paths = root.findall(".//{http://www.w3.org/2000/svg}path")
    assert len(paths) >= len(result["loci"])
    assert "stroke-opacity=\"0\"" not in svg_text  # no invisible hit areas
    assert "#ff7f0e" in svg_text  # the shared locus colour, inline

    png = export("png")
    assert png.startswith("data:image/png;base64,")
    from PIL import Image

    img = Image.open(io.BytesIO(base64.b64decode(png.split(",", 1)[1])))
    view = page.execute_script("return window.rangeloc.state.view")
    assert img.size == (round(view["W"]), round(view["H"]))
    # The drawing is in it: some pixels have the locus orange.
    rgb = np.asarray(img.convert("RGB")).reshape(-1, 3).astype(int)
    assert np.sum(np.all(np.abs(rgb - [255, 127, 14]) < 30, axis=1)) > 200

    # The buttons really download files.
    for button, suffix in (("dl-json", ".json"), ("dl-png", ".png"), ("dl-svg", ".svg"), ("dl-geojson", ".geojson")):
        page.find_element("id", button).click()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            files = [p for p in page.downloads.iterdir() if p.name.endswith(suffix)]
            if files and files[0].stat().st_size > 0:
                break
            time.sleep(0.05)
        assert files and files[0].name.startswith("square5-loci"), list(page.downloads.iterdir())
    assert console_problems(page) == []
    assert_only_local_requests(page, server)
