"""DJI .SRT telemetry (flights.dji_srt): both forms DJI writes, heights, GPS, the focal length
and what a bad file says."""
import math

import numpy as np
import pytest
from windowcount.flights.dji_srt import focal_35mm_to_px, parse_srt, read_srt
from windowcount.flights.record import FlightError

from tests.helpers.video_flights import srt_text


@pytest.mark.parametrize("form", ["new", "old"])
def test_both_forms_give_heights_times_gps_and_the_focal_length(form):
    t = parse_srt(srt_text([1.3, 1.6, 2.0], fps=30.0, f35=24.0, form=form))
    assert t.frame.tolist() == [1, 2, 3]
    np.testing.assert_allclose(t.height_m, [1.3, 1.6, 2.0])
    np.testing.assert_allclose(t.start_s, [0.0, 0.033, 0.067], atol=1e-3)
    np.testing.assert_allclose(t.end_s - t.start_s, 1 / 30, atol=1.5e-3)
    np.testing.assert_allclose(t.focal_35mm, 24.0)  # the older form's 240 is tenths of a millimetre
    assert t.gps == pytest.approx((48.840201, 2.350199), abs=1e-6)
    assert any("tenths" in n for n in t.notes) == (form == "old")


def test_the_issue_examples_parse():
    new = ("1\n00:00:00,000 --> 00:00:00,033\n<font size=\"28\">FrameCnt: 1, DiffTime: 33ms\n"
           "[focal_len: 24.00] [latitude: 48.84] [longitude: 2.35] [rel_alt: 1.300 abs_alt: 520.123]</font>\n")
    old = "1\n00:00:00,000 --> 00:00:00,033\nSrtCnt : 1\n[focal_len : 240] [rel_alt: 1.300 abs_alt: 520.123]\n"
    for text in (new, old, new.replace("\n", "\r\n"), "\ufeff" + new):
        t = parse_srt(text)
        assert t.height_m.tolist() == [1.3] and t.focal_35mm.tolist() == [24.0]
    assert parse_srt(new).gps == (48.84, 2.35) and parse_srt(old).gps is None


def test_a_zero_fix_is_no_fix_and_absolute_altitude_is_a_fallback():
    text = ("1\n00:00:00,000 --> 00:00:00,500\n[latitude: 0.000000] [longitude: 0.000000] [altitude: 520.0]\n\n"
            "2\n00:00:00,500 --> 00:00:01,000\n[latitude: 0.000000] [longitude: 0.000000] [altitude: 522.5]\n")
    t = parse_srt(text)
    assert t.gps is None and t.height_m.tolist() == [0.0, 2.5]
    assert any("no rel_alt" in n for n in t.notes)
    assert t.focal_35mm_median is None


def test_bad_files_name_the_file_and_the_form(tmp_path):
    with pytest.raises(FlightError, match="no subtitle block"):
        parse_srt("hello\nworld\n")
    with pytest.raises(FlightError, match=r"no height in any block; expected \[rel_alt"):
        parse_srt("1\n00:00:00,000 --> 00:00:00,033\n[iso: 100]\n")
    gap = srt_text([1.0, 2.0], 2.0, 24.0).replace("[rel_alt: 2.000 abs_alt: 522.000]", "")
    with pytest.raises(FlightError, match=r"SRT text:\d+: a subtitle block without a height"):
        parse_srt(gap)
    with pytest.raises(FlightError, match="no such telemetry file"):
        read_srt(tmp_path / "missing.SRT")
    p = tmp_path / "latin.SRT"
    p.write_bytes(srt_text([1.0], 2.0, 24.0).replace("ms", "\xb5s").encode("latin-1"))
    assert read_srt(p).path == p  # not UTF-8: read as Latin-1


def test_the_diagonal_rule():
    # a 24 mm equivalent lens: fx = 24 / 43.27 of the diagonal (3840 x 2160: 4405.8 px)
    assert focal_35mm_to_px(24.0, 3840, 2160) == pytest.approx(24.0 * math.hypot(3840, 2160) / 43.27)
    assert focal_35mm_to_px(24.0, 3840, 2160) == pytest.approx(2443.8, abs=0.1)
