"""A real flight is scored from a ``truth.json`` holding only its counts: ``{"windows", "storeys"}``,
optionally ``windows_per_storey`` (compared storey by storey) and a ratio (only when present).
Malformed files are errors naming the file and the form expected."""
from __future__ import annotations

import hashlib
import json
import math
import shutil
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from windowcount.config import CONFIG_DIR
from windowcount.eval.counting_metrics import TRUTH_FORM, counting_metrics, evaluate_sequences, load_counts
from windowcount.pipelines.eval_report import write_counting_tables
from windowcount.pipelines.ground_truth_boxes import ground_truth_detections
from windowcount.structures import Detections

from tests.helpers.count_flights import write_small_flight


def _truth(folder: Path, doc) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "truth.json").write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return folder


def test_minimal_truth_is_enough_and_the_ratio_only_when_present(tmp_path):
    a = _truth(tmp_path / "001", {"windows": 7, "storeys": 3})
    b = _truth(tmp_path / "002", {"windows": 9, "storeys": 4, "window_to_facade_ratio": 0.2})
    count = {"001": {"windows": 6, "storeys": 3, "windows_per_storey": [2, 2, 2], "window_to_facade_ratio": 0.25},
             "002": {"windows": 9, "storeys": 4, "windows_per_storey": [3, 2, 2, 2], "window_to_facade_ratio": 0.23}}
    r = evaluate_sequences([a, b], lambda d: count[d.name])
    f1, f2 = r["per_flight"]["001"], r["per_flight"]["002"]
    assert f1["window_error"] == -1 and f1["storey_exact"] and math.isnan(f1["ratio_error"])
    assert f1["per_storey_exact"] is None and f1["windows_per_storey_true"] is None  # not given: not scored
    assert f2["ratio_error"] == pytest.approx(0.03)
    assert r["all"]["ratio_mae"] == pytest.approx(0.03) and r["all"]["both_exact_rate"] == 0.5
    assert math.isnan(r["all"]["per_storey_exact_rate"]) and r["all"]["n_flights_per_storey"] == 0


def test_windows_per_storey_is_compared_storey_by_storey():
    pred = [{"windows": 6, "storeys": 3, "windows_per_storey": [2, 2, 2]},
            {"windows": 6, "storeys": 3, "windows_per_storey": [3, 1, 2]},  # same totals, one window a storey off
            {"windows": 5, "storeys": 2, "windows_per_storey": [3, 2]}]
    truth = [{"windows": 6, "storeys": 3, "windows_per_storey": [2, 2, 2]},
             {"windows": 6, "storeys": 3, "windows_per_storey": [2, 2, 2]},
             {"windows": 6, "storeys": 3, "windows_per_storey": [2, 2, 2]}]
    r = counting_metrics(pred, truth, ["same", "shifted", "fewer"])
    f = r["per_flight"]
    assert f["same"]["per_storey_exact"] is True and f["same"]["per_storey_error"] == [0, 0, 0]
    assert f["shifted"]["window_exact"] and f["shifted"]["storey_exact"] and f["shifted"]["per_storey_exact"] is False
    assert f["shifted"]["per_storey_error"] == [1, -1, 0]
    assert f["fewer"]["per_storey_exact"] is False and f["fewer"]["per_storey_error"] is None  # storeys differ
    assert r["all"]["per_storey_exact_rate"] == pytest.approx(1 / 3) and r["all"]["n_flights_per_storey"] == 3


@pytest.mark.parametrize("text, msg", [
    ('[7, 3]', r"expected a JSON object, got list"),
    ('{"windows": 7}', r"missing 'storeys' \(accepted keys: storeys, "),
    ('{"windows": "7", "storeys": 3}', r"'windows' must be a non-negative whole number, got '7'"),
    ('{"windows": 7, "storeys": -1}', r"'storeys' must be a non-negative whole number, got -1"),
    ('{"windows": 7, "storeys": 3, "windows_per_storey": 7}', r"'windows_per_storey' must be a list"),
    ('{"windows": 7, "storeys": 3, "windows_per_storey": [3, 2, 1]}', r"3 storeys summing to 6 windows, but the file "
                                                                     r"says 3 storeys and 7 windows"),
    ('{"windows": 7, "storeys": 3, "windows_per_storey": [3, 4]}', r"has 2 storeys"),
    ('{"windows": 7, "storeys": 3, "windows_per_storey": [3, 2, 2.5]}', r"'windows_per_storey\[2\]' must be"),
    ('{"windows": 7, "storeys": 3, "windows_per_storey": [3, [2], 2]}', r"'windows_per_storey\[1\]' must be"),
    ('{"windows": 7, "storeys": 3, "window_to_facade_ratio": "a lot"}', r"'window_to_facade_ratio' must be a non-neg"),
    ('{windows: 7}', r"not valid JSON \(line 1"),
])
def test_a_malformed_truth_names_the_file_and_the_form(tmp_path, text, msg):
    folder = _truth(tmp_path / "flight", text)
    with pytest.raises(ValueError, match=msg) as e:
        evaluate_sequences([folder], lambda d: pytest.fail("counted before the truth was checked"))
    assert str(folder / "truth.json") in str(e.value) and TRUTH_FORM in str(e.value)


def test_a_missing_truth_says_what_to_write(tmp_path):
    (tmp_path / "flight").mkdir()
    with pytest.raises(FileNotFoundError, match=r"no truth.json in: .*flight/truth.json; write each as a JSON object"):
        evaluate_sequences([tmp_path / "flight"], lambda d: {})


def test_a_bom_is_no_error(tmp_path):
    p = tmp_path / "truth.json"
    p.write_bytes(b"\xef\xbb\xbf" + json.dumps({"windows": 2, "storeys": 1}).encode())
    assert load_counts(p) == {"windows": 2, "storeys": 1, "window_to_facade_ratio": None, "windows_per_storey": None}


def test_the_counting_table(tmp_path):
    r = counting_metrics([{"windows": 6, "storeys": 3, "windows_per_storey": [3, 1, 2]}],
                         [{"windows": 6, "storeys": 3, "windows_per_storey": [2, 2, 2]}], ["bakul1"])
    from windowcount.pipelines.eval_run import json_safe

    md = write_counting_tables(tmp_path, json_safe(r))
    assert "| bakul1 | 6 | 6 | 0 | 3 | 3 | 0 | 3 1 2 | 2 2 2 | no | n/a |" in md
    assert "0.0 % of 1" in md and (tmp_path / "counting.md").read_text() == md
    rows = (tmp_path / "counting.csv").read_text().splitlines()
    assert rows[0].startswith("Flight,W,W true") and rows[1].startswith("bakul1,6,6,0,3,3,0,3 1 2,2 2 2,no,")


# ----------------------------------------------------------------------------- through evaluate.py
def _digest(img: np.ndarray) -> str:
    return hashlib.sha1(np.ascontiguousarray(img).tobytes()).hexdigest()


class KnownWindows:
    """``detector._target_``: finds a rendered flight's annotated windows (recognised by the
    frame's pixels), as a detector that knows the facade would; the "checkpoint" names that flight."""

    def __init__(self, path: str) -> None:
        source = Path(json.loads(Path(path).read_text())["flight"])
        self.known = {}
        for name, det in ground_truth_detections(source).items():
            rgb = cv2.imread(str(source / "images" / name), cv2.IMREAD_COLOR)[..., ::-1]
            self.known[_digest(rgb)] = det

    def predict(self, image: np.ndarray, **kwargs) -> Detections:
        det = self.known.get(_digest(image), Detections())
        return Detections(det.quads, np.full(len(det), 0.9), "model")


@pytest.fixture(scope="module")
def real_like_flight(tmp_path_factory):
    """A rendered flight stripped to what a real one has: frames, telemetry, sequence.yaml;
    its annotations stay beside it, for the fake detector only."""
    root = tmp_path_factory.mktemp("real")
    source = write_small_flight(root / "rendered")
    flight = root / "bakul_like"
    flight.mkdir()
    for name in ("images", "telemetry.csv", "sequence.yaml"):
        (shutil.copytree if (source / name).is_dir() else shutil.copy)(source / name, flight / name)
    ckpt = root / "detector.json"
    ckpt.write_text(json.dumps({"flight": str(source)}))
    return flight, ckpt


def test_evaluate_scores_a_real_flight_from_its_minimal_truth(real_like_flight, tmp_path):
    from windowcount.pipelines.evaluation import evaluate_from_config

    flight, ckpt = real_like_flight
    truth = {"windows": 3, "storeys": 2, "windows_per_storey": [2, 1]}
    (flight / "truth.json").write_text(json.dumps(truth))
    out = tmp_path / "eval"
    over = ["detector._target_=tests.eval.test_real_flight_truth.KnownWindows", "postproc=off", "mapping.border_px=0.0",
            "panorama.enabled=false", "detections_sheet.enabled=false"]
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("evaluate", overrides=[f"sequences=[{flight}]", f"output_dir={out}", f"counting.count_fn.ckpt={ckpt}",
                                             f"counting.count_fn.overrides=[{','.join(repr(o) for o in over)}]"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = evaluate_from_config(cfg)
    counted = json.loads((out / "counting" / flight.name / "count.json").read_text())
    assert counted["detections"] == "model" and counted["windows"] > 0  # the detector ran, no annotations read
    f = doc["counting"]["per_flight"][flight.name]
    assert (f["windows_pred"], f["storeys_pred"]) == (counted["windows"], counted["storeys"])
    assert f["window_error"] == counted["windows"] - 3 and f["storey_error"] == counted["storeys"] - 2
    assert f["windows_per_storey_true"] == [2, 1] and f["windows_per_storey_pred"] == counted["windows_per_storey"]
    assert f["per_storey_exact"] == (counted["windows_per_storey"] == [2, 1])
    assert f["ratio_true"] is None and f["ratio_error"] is None  # no ratio in the truth: none scored (NaN -> null)
    on_disk = json.loads((out / "metrics.json").read_text())["counting"]
    assert on_disk["all"]["n_flights"] == 1 and on_disk["all"]["n_flights_per_storey"] == 1
    assert on_disk["all"]["ratio_mae"] is None
