import json
import math

import pytest

from windowcount.eval.counting_metrics import counting_metrics, evaluate_sequences, load_counts, normalize_counts


def test_per_flight_errors_and_rates():
    pred = [
        {"windows": 20, "storeys": 5, "window_to_facade_ratio": 0.30},
        {"windows": 18, "storeys": 4, "window_to_facade_ratio": 0.20},
        {"windows": 12, "storeys": 3},
    ]
    truth = [
        {"window_count": 20, "storey_count": 5, "window_to_facade_ratio": 0.25},
        {"windows": 20, "storeys": 5, "window_to_facade_ratio": 0.25},
        {"windows": 10, "storeys": 3, "window_to_facade_ratio": 0.5},
    ]
    r = counting_metrics(pred, truth, ["f1", "f2", "f3"])
    f = r["per_flight"]
    assert f["f1"]["window_error"] == 0 and f["f1"]["window_exact"] and f["f1"]["storey_exact"]
    assert f["f2"]["window_error"] == -2 and f["f2"]["storey_error"] == -1
    assert f["f3"]["window_error"] == 2 and math.isnan(f["f3"]["ratio_error"])
    a = r["all"]
    assert a["window_mae"] == pytest.approx(4 / 3)
    assert a["window_bias"] == pytest.approx(0.0)
    assert a["window_mare"] == pytest.approx((0 + 0.1 + 0.2) / 3)
    assert a["window_exact_rate"] == pytest.approx(1 / 3)
    assert a["storey_exact_rate"] == pytest.approx(2 / 3)
    assert a["both_exact_rate"] == pytest.approx(1 / 3)
    assert a["storey_mae"] == pytest.approx(1 / 3)
    assert a["ratio_mae"] == pytest.approx(0.05)  # over the two flights with both ratios
    assert a["n_flights"] == 3


def test_counts_as_lists_and_bad_values():
    assert normalize_counts({"windows": [1, 2, 3], "storeys": 1})["windows"] == 3
    with pytest.raises(ValueError, match="missing 'storeys'"):
        normalize_counts({"windows": 3}, "x.json")
    with pytest.raises(ValueError, match="non-negative whole number"):
        normalize_counts({"windows": 2.5, "storeys": 1})
    with pytest.raises(ValueError, match="non-negative number"):
        normalize_counts({"windows": 2, "storeys": 1, "wwr": "big"})


def test_empty_flight_list():
    r = counting_metrics([], [])
    assert r["all"]["n_flights"] == 0 and math.isnan(r["all"]["window_mae"])


def test_evaluate_sequences_reads_truth_files(tmp_path):
    for name, (w, s) in {"001": (12, 3), "002": (16, 4)}.items():
        d = tmp_path / name
        d.mkdir()
        (d / "truth.json").write_text(json.dumps({"windows": w, "storeys": s, "window_to_facade_ratio": 0.2}))
    counts = {"001": {"windows": 12, "storeys": 3}, "002": {"windows": 15, "storeys": 4}}
    r = evaluate_sequences([tmp_path / "001", tmp_path / "002"], lambda d: counts[d.name])
    assert r["per_flight"]["002"]["window_error"] == -1
    assert r["all"]["window_exact_rate"] == 0.5 and r["all"]["storey_exact_rate"] == 1.0
    with pytest.raises(FileNotFoundError, match="truth.json"):
        evaluate_sequences([tmp_path], lambda d: {})


def test_load_counts_names_file_on_bad_json(tmp_path):
    p = tmp_path / "truth.json"
    p.write_text("{windows: 3}")
    with pytest.raises(ValueError, match="truth.json: not valid JSON"):
        load_counts(p)


def test_mae_and_bias_with_errors_of_both_signs():
    # storeys +1 and -1: they cancel in the bias, not in the MAE; windows +3 and -1 likewise
    pred = [{"windows": 13, "storeys": 5}, {"windows": 9, "storeys": 3}]
    truth = [{"windows": 10, "storeys": 4}, {"windows": 10, "storeys": 4}]
    a = counting_metrics(pred, truth)["all"]
    assert a["storey_mae"] == 1.0 and a["storey_bias"] == 0.0
    assert a["window_mae"] == 2.0 and a["window_bias"] == 1.0
    assert a["window_mare"] == pytest.approx((0.3 + 0.1) / 2)
    assert a["storey_exact_rate"] == 0.0 and a["window_exact_rate"] == 0.0 and a["both_exact_rate"] == 0.0
    # three flights, storey errors +2, -1, -1: bias 0, MAE 4/3; window errors -4, +1, +1: bias -2/3, MAE 2
    pred = [{"windows": 6, "storeys": 6}, {"windows": 11, "storeys": 3}, {"windows": 11, "storeys": 3}]
    truth = [{"windows": 10, "storeys": 4}] * 3
    r = counting_metrics(pred, truth, ["x", "y", "z"])
    assert [r["per_flight"][n]["storey_error"] for n in "xyz"] == [2, -1, -1]
    assert [r["per_flight"][n]["window_error"] for n in "xyz"] == [-4, 1, 1]
    a = r["all"]
    assert a["storey_mae"] == pytest.approx(4 / 3) and a["storey_bias"] == pytest.approx(0.0, abs=1e-12)
    assert a["window_mae"] == pytest.approx(2.0) and a["window_bias"] == pytest.approx(-2 / 3)
    # the existing hand case's bias (errors 0, -1, 0)
    r = counting_metrics([{"windows": 1, "storeys": 5}, {"windows": 1, "storeys": 4}, {"windows": 1, "storeys": 3}],
                         [{"windows": 1, "storeys": 5}, {"windows": 1, "storeys": 5}, {"windows": 1, "storeys": 3}])
    assert r["all"]["storey_bias"] == pytest.approx(-1 / 3) and r["all"]["storey_mae"] == pytest.approx(1 / 3)
