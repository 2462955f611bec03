"""Issue 31's targets, measured: for each flight folder given, ``count`` (shipped model) into a
fresh folder, then

- report.html opened in headless Chromium (Selenium, Debian's chromium + chromedriver): every
  request it makes is a file of the output folder (none leaves it), every counted window id is
  on it (``data-window-id``), its images load;
- facade.dxf read back with ezdxf and facade.ifc with ifcopenshell: W windows and S storeys;
- a corrections file that removes one id (the first), counted again: W - 1, recorded in
  count.json's ``corrections``;
- the page's weight (report.html + everything under report/) and the time report.html and the
  exports add to ``count`` (wall time of the command with them on and off, ``--repeats`` each,
  alternated, medians).

    python -m benchmarks.report_targets FLIGHT_DIR ... [--out DIR] [--repeats 3] [--extra KEY=VALUE ...]

Prints the machine and one line per flight; exits 1 when a check fails.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.machine import cpu_model  # noqa: E402
from tests.helpers.browser import headless_chromium, requests_made  # noqa: E402

OFF = ["report.enabled=false", "exports.dxf=false", "exports.ifc=false", "exports.csv=false"]


def _count(seq: str, out: Path, extra: list[str], fresh: bool = True) -> float:
    if fresh and out.exists():
        shutil.rmtree(out)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "count.py", f"sequence={seq}", f"output_dir={out}", "progress=false", *extra],
                       capture_output=True, text=True, env={**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1"})
    dt = time.perf_counter() - t0
    if r.returncode:
        raise SystemExit(f"count failed on {seq}:\n{r.stderr[-2000:]}")
    return dt


def _page_check(driver, out: Path, doc: dict) -> dict:
    from selenium.webdriver.common.by import By

    requests_made(driver)
    driver.get((out / "report.html").as_uri())
    urls = requests_made(driver)
    outside = [u for u in urls if not u.startswith(out.as_uri() + "/")]
    ids = {int(e.get_attribute("data-window-id")) for e in driver.find_elements(By.CSS_SELECTOR, "[data-window-id]")}
    broken = driver.execute_script("return Array.from(document.images).filter(i => !i.complete || i.naturalWidth == 0).length")
    want = {w["id"] for w in doc["unique_windows"]}
    return {"requests": len(urls), "outside": outside, "ids_ok": want <= ids, "broken_images": broken}


def _exports_check(out: Path) -> tuple[int, int, int, int]:
    import ezdxf
    import ifcopenshell

    msp = ezdxf.readfile(out / "facade.dxf").modelspace()
    dxf_w = len(msp.query('LWPOLYLINE[layer=="WINDOWS"]'))
    dxf_s = len(msp.query('LINE[layer=="STOREYS"]'))
    ifc = ifcopenshell.open(str(out / "facade.ifc"))
    return dxf_w, dxf_s, len(ifc.by_type("IfcWindow")), len(ifc.by_type("IfcBuildingStorey"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("flights", nargs="+")
    ap.add_argument("--out", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--extra", nargs="*", default=[])
    a = ap.parse_args(argv)
    root = Path(a.out or tempfile.mkdtemp(prefix="report_targets_"))
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}")
    failed = False
    driver = headless_chromium(root / "profile")
    try:
        for seq in a.flights:
            name = Path(seq).name
            on, off = [], []
            for r in range(a.repeats):  # alternated: a busy spell of the machine hits both
                on.append(_count(seq, root / name / "on", a.extra))
                off.append(_count(seq, root / name / "off", [*a.extra, *OFF]))
            out = root / name / "on"
            doc = json.loads((out / "count.json").read_text())
            page = _page_check(driver, out, doc)
            weight = (out / "report.html").stat().st_size + sum(p.stat().st_size for p in (out / "report").iterdir())
            dxf_w, dxf_s, ifc_w, ifc_s = _exports_check(out)
            first = doc["unique_windows"][0]["id"] if doc["unique_windows"] else None
            corrected = None
            if first is not None:
                corr = root / name / "corrections.json"
                corr.write_text(json.dumps({"remove": [first]}))
                _count(seq, out, [*a.extra, f"corrections={corr}"], fresh=False)
                after = json.loads((out / "count.json").read_text())
                corrected = (after["windows"], after["corrections"]["removed"], after["corrections"]["before"]["windows"])
            w, s = doc["windows"], doc["storeys"]
            ok = (not page["outside"] and page["ids_ok"] and page["broken_images"] == 0 and (dxf_w, ifc_w) == (w, w)
                  and (dxf_s, ifc_s) == (s, s) and (corrected is None or corrected == (w - 1, [first], w))
                  and weight < 5e6)
            failed |= not ok
            added = statistics.median(on) - statistics.median(off)
            print(f"{name}: W={w} S={s} frames={doc['frames']} | page: {page['requests']} requests, "
                  f"{len(page['outside'])} outside the folder, ids {'all' if page['ids_ok'] else 'MISSING'}, "
                  f"{page['broken_images']} broken images, {weight / 1e6:.2f} MB | dxf {dxf_w} windows {dxf_s} storeys, "
                  f"ifc {ifc_w} windows {ifc_s} storeys | remove id {first}: W {corrected[0] if corrected else '-'} "
                  f"| count {statistics.median(off):.2f} s -> {statistics.median(on):.2f} s (+{added:.2f} s, medians of "
                  f"{a.repeats}) | {'ok' if ok else 'FAILED'}")
    finally:
        driver.quit()
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
