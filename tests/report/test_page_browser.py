"""report.html in a real headless browser (Debian's chromium through Selenium): it renders from a
file:// URL with no network request, shows every counted window by id, and its clicks produce the
corrections file that `count ... corrections=FILE` reads, which gives W - 1.

Skipped where chromium or chromedriver is missing, except in CI (``CI=true``, set by .ci/run,
which installs both): there a missing browser fails the test.
"""
import hashlib
import json
import os
import time
import warnings
from pathlib import Path

import pytest

from tests.helpers.count_flights import count_cfg, write_small_flight

from tests.helpers.browser import CHROMIUM, DRIVER, have_browser, headless_chromium, requests_made

HAVE_BROWSER = have_browser()
if not HAVE_BROWSER and os.environ.get("CI", "").lower() != "true":
    pytest.skip("no chromium + chromedriver (apt-get install -y chromium chromium-driver)", allow_module_level=True)


@pytest.fixture(scope="module")
def counted(tmp_path_factory):
    """A small synthetic flight counted (ground-truth boxes) into an output folder with its page."""
    from windowcount.pipelines.counting_pipeline import run_count
    from windowcount.pipelines.ground_truth_boxes import gt_detections_csv

    root = tmp_path_factory.mktemp("page")
    seq = write_small_flight(root)
    det = gt_detections_csv(seq, root / "gt.csv")
    out = root / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = run_count(count_cfg(sequence=seq, detections=det, output_dir=out, **{"mapping.border_px": 0.0}))
    return seq, det, out, doc


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    assert HAVE_BROWSER, f"CI=true but no browser: {CHROMIUM}, {DRIVER} (apt-get install -y chromium chromium-driver)"
    downloads = tmp_path_factory.mktemp("downloads")
    driver = headless_chromium(tmp_path_factory.mktemp("profile"), downloads)
    yield driver, downloads
    driver.quit()


def _wait_for(path: Path, timeout: float = 10.0) -> Path:
    t0 = time.time()
    while time.time() - t0 < timeout:
        if path.exists() and path.stat().st_size > 0:
            return path
        time.sleep(0.1)
    raise AssertionError(f"{path} was not downloaded in {timeout} s")


def test_the_page_renders_offline_with_every_window_and_saves_corrections(counted, browser):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    seq, det, out, doc = counted
    driver, downloads = browser
    requests_made(driver)  # the browser's own start page, before ours
    driver.get((out / "report.html").as_uri())
    assert driver.find_element(By.TAG_NAME, "h1").text == f"{doc['windows']} windows, {doc['storeys']} storeys"
    # every request the page made is for a file in the output folder: no network request
    urls = requests_made(driver)
    assert urls[0] == (out / "report.html").as_uri() and len(urls) > 3, urls
    assert all(u.startswith(out.as_uri() + "/") for u in urls), urls
    broken = driver.execute_script("return Array.from(document.images).filter(i => !i.complete || i.naturalWidth == 0).length")
    assert broken == 0
    ids = {w["id"] for w in doc["unique_windows"]}
    on_svg = {int(e.get_attribute("data-window-id")) for e in driver.find_elements(By.CSS_SELECTOR, "#elevation [data-window-id]")}
    cards = {int(e.get_attribute("data-window-id")) for e in driver.find_elements(By.CSS_SELECTOR, ".card[data-window-id]")}
    assert on_svg == cards == ids and len(ids) == doc["windows"]
    storeys = [e.text for e in driver.find_elements(By.CSS_SELECTOR, "#elevation text.storey:not(.head)")]
    assert storeys == [str(n) for n in range(1, doc["storeys"] + 1)]  # numbered from 1 at the lowest

    # a click marks a window "not a window"; a drag on a frame adds a box; the button saves the file
    target = sorted(ids)[0]
    driver.find_element(By.CSS_SELECTOR, f"#elevation g.window[data-window-id='{target}'] rect").click()
    assert driver.find_element(By.ID, "corrected-windows").text == str(doc["windows"] - 1)
    frame = driver.find_element(By.CSS_SELECTOR, ".frame-svg")
    driver.execute_script("arguments[0].scrollIntoView({block: 'center'})", frame)
    size = frame.size
    ActionChains(driver).move_to_element_with_offset(frame, -size["width"] // 4, -size["height"] // 4).click_and_hold() \
        .move_by_offset(size["width"] // 8, size["height"] // 8).release().perform()
    assert driver.find_element(By.ID, "added-count").text == "1"
    driver.find_element(By.ID, "save-corrections").click()
    saved = json.loads(_wait_for(downloads / "corrections.json").read_text())
    assert saved["remove"] == [target]
    assert saved["sha256"] == hashlib.sha256((out / "count.json").read_bytes()).hexdigest()
    (add,) = saved["add"]
    assert add["frame"] == frame.get_attribute("data-frame")
    x1, y1, x2, y2 = add["box"]
    assert 0 <= x1 < x2 and 0 <= y1 < y2  # in the frame's own pixels
    vb = [float(v) for v in frame.get_dom_attribute("viewBox").split()]
    # a quarter in from the left and top, an eighth of the frame wide: in frame pixels
    assert abs(x1 - vb[2] / 4) < 0.03 * vb[2] and abs((x2 - x1) - vb[2] / 8) < 0.03 * vb[2]
    assert abs(y1 - vb[3] / 4) < 0.03 * vb[3] and abs((y2 - y1) - vb[3] / 8) < 0.03 * vb[3]

    # the file the click produced, given back to count: the window stays out, the count is W - 1 and recorded
    saved_remove_only = {"remove": saved["remove"], "sha256": saved["sha256"]}
    corr = downloads / "remove_only.json"
    corr.write_text(json.dumps(saved_remove_only))
    from windowcount.pipelines.counting_pipeline import run_count

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = run_count(count_cfg(sequence=seq, detections=det, output_dir=out, corrections=str(corr),
                                    **{"mapping.border_px": 0.0}))
    assert again["windows"] == doc["windows"] - 1
    assert target not in {w["id"] for w in again["unique_windows"]}
    assert {w["id"] for w in again["unique_windows"]} == ids - {target}  # the others keep their ids
    c = again["corrections"]
    assert c["removed"] == [target] and c["removed_ids_not_found"] == []
    assert c["before"]["windows"] == doc["windows"] and c["after"]["windows"] == doc["windows"] - 1
