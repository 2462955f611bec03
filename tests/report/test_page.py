"""report.html without a browser (report.page, report.assets): a hand-made count.json rendered and
read back with html.parser (ids on the elevation and the cards, storeys from 1, warnings linked to
their windows, nothing from a network, the count's sha256 for the script, autoescaping), the
scale bar's round lengths, and the pictures: best views per window, crops, thumbnails, JPEG."""
import json
import re
from html.parser import HTMLParser

import cv2
import numpy as np
import pytest

from windowcount.report.assets import CROP_SIDE, THUMB_SIDE, best_views, jpeg_bytes, thumbnail, window_crop
from windowcount.report.page import PageView, report_html, scale_bar_m

SHA = "ab" * 32


def _doc(**over):
    doc = {
        "sequence": "flights/bakul", "frames": 4, "windows": 3, "storeys": 2, "pitch_source": "imu",
        "depth_m": 12.5, "depth_source": "parallax", "windows_per_storey": [2, 1], "detections": "gt.csv",
        "unique_windows": [
            {"id": 0, "storey_number": 1, "box_m": [1.0, 1.0, 2.0, 2.5], "partial": False, "low_support": False, "frames": 3},
            {"id": 2, "storey_number": 1, "box_m": [3.0, 1.0, 4.0, 2.5], "partial": True, "visible_fraction": 0.6,
             "low_support": True, "frames": 2},
            {"id": 5, "storey_number": 2, "box_m": [1.0, 4.0, 2.0, 5.5], "partial": False, "low_support": False, "frames": 4},
        ],
        "fusion": {"rejected": [{"id": "r0", "box_m": [5.0, 1.0, 6.0, 2.5], "reason": "few views", "detections": 1,
                                 "expected_views": 4}]},
        "warnings": ["window 2 is cut by the frame edge", "candidate r0 rejected next to windows 0 and 5",
                     "a warning naming nothing"],
        "warning_windows": [[2], ["r0", 0, 5]],  # the third warning has no entry
        "provenance": {"package": "windowcount", "version": "0.0", "config": {"mapping": {"border_px": 2.0}}},
    }
    doc.update(over)
    return doc


def _view(**over):
    kw = dict(elevation_src="report/elevation.png", extent_m=(0.0, 0.0, 7.0, 6.0),
              crops={0: [{"src": "report/crop_0_0.jpg", "frame": "img_1.jpg", "score": 0.9}]},
              frames=[{"name": "img_1.jpg", "src": "report/frame_0000.jpg", "width": 640, "height": 480,
                       "boxes": [[1, 2, 30, 40, "model", 0], [5, 5, 10, 10, "user", None]]}],
              count_sha256=SHA)
    kw.update(over)
    return PageView(**kw)


class _Page(HTMLParser):
    """Every start tag with its attributes, the text inside each element by id, and the scripts."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict]] = []
        self.stack: list[tuple[str, dict]] = []
        self.texts: dict[str, str] = {}
        self.storey_labels: list[str] = []
        self.scripts: list[tuple[dict, str]] = []
        self._script = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "script":
            self._script = (a, [])
        self.stack.append((tag, a))

    def handle_startendtag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_endtag(self, tag):
        if tag == "script" and self._script is not None:
            self.scripts.append((self._script[0], "".join(self._script[1])))
            self._script = None
        while self.stack:
            t, _ = self.stack.pop()
            if t == tag:
                break

    def handle_data(self, data):
        if self._script is not None:
            self._script[1].append(data)
        if self.stack:
            tag, a = self.stack[-1]
            if tag == "text" and a.get("class") == "storey":
                self.storey_labels.append(data)
        for _, a in self.stack:
            if "id" in a:
                self.texts[a["id"]] = self.texts.get(a["id"], "") + data


def _parse(html: str) -> _Page:
    p = _Page()
    p.feed(html)
    p.close()
    return p


@pytest.fixture(scope="module")
def page():
    html = report_html(_doc(), _view())
    return html, _parse(html)


def test_every_window_id_on_the_elevation_and_on_a_card(page):
    _, p = page
    groups = [a["data-window-id"] for t, a in p.tags if t == "g" and "data-window-id" in a]
    cards = [a["data-window-id"] for t, a in p.tags if t == "article" and "data-window-id" in a]
    assert groups == ["0", "2", "5"]
    assert cards == ["0", "2", "5"]
    assert [a["id"] for t, a in p.tags if t == "g" and "data-window-id" in a] == ["window-0", "window-2", "window-5"]
    assert [a["id"] for t, a in p.tags if t == "article"] == ["card-0", "card-2", "card-5"]
    classes = {a["data-window-id"]: a["class"] for t, a in p.tags if t == "g" and "data-window-id" in a}
    assert classes == {"0": "window", "2": "window partial low", "5": "window"}


def test_window_rectangles_are_in_metres_y_down_from_the_top(page):
    html, _ = page
    g = re.search(r'<g class="window"[^>]*data-window-id="5".*?</g>', html, re.S).group(0)
    # box [1, 4, 2, 5.5] in an extent of height 6: x 1, y 6 - 5.5, 1 x 1.5
    assert '<rect x="1.0" y="0.5" width="1.0" height="1.5"/>' in g


def test_storey_labels_are_1_to_s(page):
    html, p = page
    assert p.storey_labels == ["1", "2"]  # the "storey" heading is class "storey head"
    ys = re.findall(r'<text class="storey" x="[^"]+" y="([^"]+)">(\d+)</text>', html)
    # each label at the middle of its storey's band: 6 - (1 + 2.5) / 2 and 6 - (4 + 5.5) / 2
    assert [(float(y), n) for y, n in ys] == [(4.25, "1"), (1.25, "2")]
    assert [re.sub(r"\s+", " ", p.texts[f"card-{i}"]).split("storey ")[1][0] for i in (0, 2, 5)] == ["1", "1", "2"]


def test_each_warning_links_its_windows_and_candidates(page):
    html, p = page
    section = re.search(r'<ul id="warnings">(.*?)</ul>', html, re.S).group(1)
    items = re.findall(r"<li>(.*?)</li>", section, re.S)
    assert len(items) == 3
    assert re.findall(r'href="([^"]+)"', items[0]) == ["#window-2"]
    assert re.findall(r'href="([^"]+)"', items[1]) == ["#rejected-r0", "#window-0", "#window-5"]
    assert re.findall(r'href="([^"]+)"', items[2]) == []
    assert items[2].strip() == "a warning naming nothing"
    # every in-page link reaches an element of the page
    ids = {a["id"] for _, a in p.tags if "id" in a}
    targets = [a["href"][1:] for t, a in p.tags if t == "a" and a.get("href", "").startswith("#")]
    assert targets and set(targets) <= ids
    assert "rejected-r0" in ids


def test_nothing_is_fetched_from_a_network(page):
    _, p = page
    refs = [(t, k, v) for t, a in p.tags for k, v in a.items() if k in ("src", "href") and v is not None]
    assert ("img", "src", "report/crop_0_0.jpg") in refs
    assert ("image", "href", "report/elevation.png") in refs and ("image", "href", "report/frame_0000.jpg") in refs
    assert ("a", "href", "count.json") in refs
    assert not [r for r in refs if re.match(r"\s*(https?:)?//", r[2], re.I)]
    # no attribute but the SVG namespace names a URL at all
    urls = [(t, k, v) for t, a in p.tags for k, v in a.items() if v and re.search(r"https?://", v, re.I)]
    assert urls and all(k == "xmlns" and v == "http://www.w3.org/2000/svg" for _, k, v in urls)
    assert not [a for t, a in p.tags if t in ("link", "iframe", "object", "embed")]
    assert all("src" not in a for t, a in p.tags if t == "script")  # inline scripts only


def test_the_data_script_holds_the_count_sha256(page):
    _, p = page
    data = [s for a, s in p.scripts if a.get("id") == "count-data"]
    assert len(data) == 1
    assert json.loads(data[0]) == {"count_sha256": SHA, "count_json": "count.json", "windows": [0, 2, 5],
                                   "frames": {"img_1.jpg": [640, 480]}}
    assert len(p.scripts) == 2


def test_frames_boxes_and_crops(page):
    _, p = page
    dets = [a for t, a in p.tags if t == "rect" and a.get("class") == "det"]
    assert [(a["x"], a["y"], a["width"], a["height"]) for a in dets] == [("1", "2", "29", "38"), ("5", "5", "5", "5")]
    assert dets[0]["data-of-window"] == "0" and "data-of-window" not in dets[1]
    assert "#ff0000" in dets[0]["style"] and "#00c8ff" in dets[1]["style"]
    assert [a.get("data-frame") for t, a in p.tags if t == "figure" and a.get("class") == "frame"] == ["img_1.jpg"]


def test_scale_bar_in_the_page(page):
    html, _ = page
    bar = re.search(r'<g class="scalebar".*?</g>', html, re.S).group(0)
    assert 'width="1.0"' in bar and ">1 m</text>" in bar  # 7 m wide: a fifth is 1.4, the bar 1 m


def test_autoescaping():
    evil = "flights/<script>alert(1)</script>&"
    frame = 'a</script><script>alert(2)</script>.jpg'
    html = report_html(_doc(sequence=evil), _view(frames=[{"name": frame, "src": "report/f.jpg", "width": 10,
                                                           "height": 10, "boxes": []}]))
    assert "<script>alert(1)" not in html
    assert html.count("flights/&lt;script&gt;alert(1)&lt;/script&gt;&amp;") == 3  # title, header, command line
    # in the JSON data script "</" is written "<\/": the frame name cannot close it
    assert html.count("</script>") == 2
    assert "<figcaption>a&lt;/script&gt;&lt;script&gt;alert(2)&lt;/script&gt;.jpg</figcaption>" in html
    p = _parse(html)
    assert len(p.scripts) == 2
    data = json.loads([s for a, s in p.scripts if a.get("id") == "count-data"][0])
    assert list(data["frames"]) == [frame]


def test_corrections_row_only_when_corrected():
    assert "<th>Corrected</th>" not in report_html(_doc(), _view())
    html = report_html(_doc(corrections={"before": {"windows": 4, "storeys": 2}, "removed": [7, 9],
                                         "added": [{"frame": "img_1.jpg", "box": [1, 2, 3, 4]}]}), _view())
    row = re.sub(r"\s+", " ", re.search(r"<tr><th>Corrected</th><td>(.*?)</td></tr>", html, re.S).group(1))
    assert row == "from 4 windows / 2 storeys: removed 7, 9, added 1 box(es)"


def test_no_warnings_and_no_elevation_picture():
    html = report_html(_doc(warnings=[], warning_windows=[]), _view(elevation_src=None))
    assert 'id="warnings"' not in html and "<p>None.</p>" in html
    assert not [a for t, a in _parse(html).tags if t == "image" and a.get("href") == "report/elevation.png"]


# --- the scale bar -----------------------------------------------------------------------------


@pytest.mark.parametrize("width,bar", [
    (10.0, 2.0),  # a fifth: 2
    (7.0, 1.0),  # 1.4: nearer 1 than 2 (ratio)
    (30.0, 5.0),  # 6
    (40.0, 10.0),  # 8: nearer 10 than 5
    (50.0, 10.0),  # 10
    (100.0, 20.0),
    (0.5, 0.1),
    (3.0, 0.5),  # 0.6
    (0.0, 0.0002),  # floored at 1 mm wide: a fifth is 0.2 mm
])
def test_scale_bar_m(width, bar):
    assert scale_bar_m(width) == pytest.approx(bar, rel=1e-9)


def test_scale_bar_is_always_1_2_or_5_times_a_power_of_ten():
    for width in np.geomspace(0.01, 5000, 97):
        b = scale_bar_m(float(width))
        mantissa = b / 10.0 ** np.floor(np.log10(b) + 1e-9)
        assert min(abs(mantissa - m) for m in (1, 2, 5)) < 1e-9
        assert 1 / 2.3 < b / (width / 5) < 2.3


# --- pictures ----------------------------------------------------------------------------------


def test_best_views_whole_first_then_by_score_at_most_per_window():
    boxes = np.array([
        [10, 10, 20, 20],  # 0: window 0, whole, 0.5
        [0, 10, 20, 20],  # 1: window 0, touches the left edge, 0.99
        [30, 30, 40, 40],  # 2: window 0, whole, 0.9
        [50, 50, 60, 60],  # 3: window 0, whole, 0.7
        [10, 10, 99, 20],  # 4: window 1, touches the right edge, 0.3
        [10, 10, 20, 20],  # 5: no window, 1.0
        [60, 60, 70, 70],  # 6: window 0, whole, 0.6
    ], float)
    labels = [0, 0, 0, 0, 1, -1, 0]
    scores = [0.5, 0.99, 0.9, 0.7, 0.3, 1.0, 0.6]
    views = best_views(labels, scores, boxes, (100, 100), 3)
    assert [v.tolist() for v in views] == [[2, 3, 6], [4], []]
    views = best_views(labels, scores, boxes, (100, 100), 3, per_window=10)
    assert [v.tolist() for v in views] == [[2, 3, 6, 0, 1], [4], []]
    views = best_views(labels, scores, boxes, (100, 100), 2, per_window=1)
    assert [v.tolist() for v in views] == [[2], [4]]


def test_best_views_border_px():
    boxes = np.array([[2, 10, 20, 20], [2.5, 10, 20, 20], [10, 10, 20, 78], [10, 1.0, 20, 20]], float)
    # frame 100 wide, 80 high; border 2 px: x1 2 is cut, 2.5 whole; y2 78 >= 80 - 2 is cut
    views = best_views([0, 0, 0, 0], [0.9, 0.1, 0.8, 0.7], boxes, (100, 80), 1, per_window=4)
    assert views[0].tolist() == [1, 0, 2, 3]
    views = best_views([0, 0, 0, 0], [0.9, 0.1, 0.8, 0.7], boxes, (100, 80), 1, per_window=4, border_px=0.5)
    assert views[0].tolist() == [0, 2, 3, 1]


def test_best_views_without_boxes():
    views = best_views(np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 4)), (100, 100), 2)
    assert len(views) == 2 and all(v.shape == (0,) for v in views)
    views = best_views([-1, -1], [0.5, 0.6], np.array([[10, 10, 20, 20]] * 2, float), (100, 100), 1)
    assert [v.tolist() for v in views] == [[]]
    assert best_views([0], [0.5], np.array([[10, 10, 20, 20]], float), (100, 100), 0) == []


def _coords(h, w):
    """An image whose pixel (y, x) holds (y, x, 7): a crop says where it was cut."""
    yy, xx = np.mgrid[0:h, 0:w]
    return np.dstack([yy, xx, np.full((h, w), 7)]).astype(np.uint8)


def test_window_crop_adds_the_margin():
    img = _coords(100, 200)
    crop = window_crop(img, [10, 20, 30, 40], max_side=1000)  # margin 0.3 of 20 px: 6 px each side
    np.testing.assert_array_equal(crop, img[14:46, 4:36])
    crop = window_crop(img, [10, 20, 30, 40], max_side=1000, margin=0.0)
    np.testing.assert_array_equal(crop, img[20:40, 10:30])


def test_window_crop_clips_at_the_borders():
    img = _coords(100, 200)
    crop = window_crop(img, [190, 90, 200, 100], max_side=1000)  # margin 3 px, beyond the corner
    np.testing.assert_array_equal(crop, img[87:100, 187:200])
    crop = window_crop(img, [-5, -5, 10, 10], max_side=1000)  # margin 4.5 px
    np.testing.assert_array_equal(crop, img[0:15, 0:15])
    crop = window_crop(img, [300, 300, 310, 310], max_side=1000)  # wholly outside: one corner pixel
    np.testing.assert_array_equal(crop, img[99:100, 199:200])


def test_window_crop_respects_max_side():
    img = np.zeros((300, 400, 3), np.uint8)
    assert window_crop(img, [0, 0, 100, 50], max_side=20, margin=0.0).shape == (10, 20, 3)
    assert window_crop(img, [0, 0, 400, 300], margin=0.0).shape == (150, CROP_SIDE, 3)
    assert window_crop(img, [100, 100, 110, 140], max_side=CROP_SIDE, margin=0.0).shape == (40, 10, 3)


def test_thumbnail_scales_down_never_up():
    small = np.arange(30 * 50 * 3, dtype=np.uint8).reshape(30, 50, 3)
    out = thumbnail(small, 480)
    assert out.shape == (30, 50, 3)
    np.testing.assert_array_equal(out, small)
    np.testing.assert_array_equal(thumbnail(small, 50), small)  # long side exactly max_side
    assert thumbnail(np.zeros((480, 960, 3), np.uint8)).shape == (THUMB_SIDE // 2, THUMB_SIDE, 3)
    assert thumbnail(np.zeros((333, 1000, 3), np.uint8), 480).shape == (160, 480, 3)
    assert thumbnail(np.zeros((1000, 10, 3), np.uint8), 100).shape == (100, 1, 3)
    view = np.zeros((40, 80, 3), np.uint8)[:, ::2]
    assert thumbnail(view, 480).flags["C_CONTIGUOUS"]


def test_thumbnail_keeps_a_flat_colour():
    img = np.full((400, 800, 3), (10, 120, 250), np.uint8)
    out = thumbnail(img, 100)
    assert out.shape == (50, 100, 3) and out.dtype == np.uint8
    assert (out == np.array([10, 120, 250], np.uint8)).all()


def test_jpeg_bytes_decodes_to_the_same_shape_and_colours():
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[..., 0] = 255  # red
    data = jpeg_bytes(rgb)
    assert isinstance(data, bytes) and data[:2] == b"\xff\xd8"
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert bgr.shape == (48, 64, 3)
    assert bgr[..., 2].min() > 240 and bgr[..., 0].max() < 15 and bgr[..., 1].max() < 15  # red stays red
    odd = np.random.default_rng(0).integers(0, 256, (37, 53, 3), dtype=np.uint8)
    lo, hi = jpeg_bytes(odd, 20), jpeg_bytes(odd, 95)
    assert cv2.imdecode(np.frombuffer(lo, np.uint8), cv2.IMREAD_COLOR).shape == (37, 53, 3)
    assert len(lo) < len(hi)
