"""The report in a real browser (headless Chromium through its driver, both from Debian's
packages, which `make test` installs where missing): it loads without console errors, every
image is there, and moving a slider of the live relighting changes the displayed score
image to G·w computed here in Python, within 1e-3 (relative RMS)."""
import json
import os
import re
import shutil

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")

pytestmark = pytest.mark.skipif(
    not (CHROMIUM and DRIVER),
    reason="no Chromium/ChromeDriver: `make test` installs Debian's chromium and "
           "chromium-driver as root; without root or apt-get this test cannot run")


@pytest.fixture(scope="module")
def report(small_demo):
    return small_demo  # demo + report of the default scene (tests/conftest.py)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage",
                 f"--user-data-dir={tmp_path_factory.mktemp('chrome')}"):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    # the driver is Debian's: Selenium's own manager would try to download one
    drv = webdriver.Chrome(service=Service(executable_path=DRIVER), options=opts)
    yield drv
    drv.quit()


def _relight_data(page):
    m = re.search(r'<script id="relight-data" type="application/json">(.*?)</script>', page,
                  re.S)
    return json.loads(m.group(1).replace("<\\/", "</"))


def test_report_in_a_browser(report, browser):
    page = (report / "report.html").read_text(encoding="utf-8")
    assert "http://" not in page and "https://" not in page  # self-contained: opens offline
    browser.get((report / "report.html").as_uri())
    browser.implicitly_wait(5)
    assert browser.execute_script("return window.relight && window.relight.ready") is True
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors
    imgs = browser.execute_script(
        "return Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth])")
    assert len(imgs) >= 6 and all(ok and w > 0 for _, ok, w in imgs), imgs
    for h in ("The device", "The scene", "The paper's claims, checked", "Live relighting",
              "Optical vs image-space scores", "Timings"):
        assert h in page, h

    data = _relight_data(page)
    series = np.load(report / "series.npz")["series"].astype(np.float64)  # (m, H, W)
    G = series.reshape(series.shape[0], -1).T
    W = np.array([p["weights"] for p in data["patterns"]])

    def canvas(name):
        return browser.execute_script(
            f"const c = document.getElementById('{name}');"
            "return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data)")

    before = canvas("rl-score")
    coef = [0.37, -0.55] + [0.0] * (len(W) - 2)
    for k, v in enumerate(coef[:len(W)]):
        browser.execute_script(f"window.relight.setCoefficient({k}, {v})")
    state = browser.execute_script("return window.relight.state()")
    w = np.asarray(coef[:len(W)]) @ W
    np.testing.assert_allclose(state["weights"], w, atol=1e-12)
    py = G @ w
    js = np.asarray(state["score"])
    assert np.sqrt(np.mean((js - py) ** 2)) / np.sqrt(np.mean(py ** 2)) < 1e-3
    assert canvas("rl-score") != before  # the displayed image changed

    browser.execute_script("window.relight.pickCap(3, 1)")  # paint a cap of one's own
    state = browser.execute_script("return window.relight.state()")
    w2 = w.copy()
    w2[3] += 1
    py2 = G @ w2
    js2 = np.asarray(state["score"])
    assert np.sqrt(np.mean((js2 - py2) ** 2)) / np.sqrt(np.mean(py2 ** 2)) < 1e-3
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors
