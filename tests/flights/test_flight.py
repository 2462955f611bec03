import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from windowcount.flights.flight import (
    FlightError, FlightWarning, height_suffix, load_frame, parse_dji_xmp, read_detections, read_flight, sync_states,
)
from windowcount.flights.tello_log import format_log_line


def _png(path: Path, value: int = 100) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.full((6, 8, 3), value, np.uint8))


def _state(h: float, pitch: float = 1, tof: float | None = None) -> dict:
    return {"pitch": pitch, "roll": 0, "yaw": 128, "tof": h + 20 if tof is None else tof, "h": h, "bat": 80, "baro": 600.0, "time": h / 10}


def _bakul(root: Path, heights=(90, 100, 130), log=None) -> Path:
    names = [f"bakul3_002_000{h}.png" if h >= 100 else f"bakul3_002_000{h}.png" for h in heights]
    names = [n.replace("000090", "00090") for n in names]
    for n in names:
        _png(root / "images" / n)
    lines = log if log is not None else [format_log_line(n, _state(h)) for n, h in zip(names, heights)]
    (root / "images" / "myfile.txt").write_text("\n".join(lines) + "\n")
    return root


def test_numeric_height_suffix_order(tmp_path):
    assert height_suffix("bakul3_002_00090.png") == 90 < height_suffix("bakul3_002_000100.png")
    root = _bakul(tmp_path, heights=(130, 90, 100))  # log lines unsorted
    f = read_flight(root)
    assert f.images == ["bakul3_002_00090.png", "bakul3_002_000100.png", "bakul3_002_000130.png"]
    np.testing.assert_allclose(f.height_m, [0.9, 1.0, 1.3])
    assert f.telemetry_kind == "tello_log" and not f.pitch_is_camera and f.pitch_offset_deg == -11.5
    assert f.camera.width == 960 and f.camera.fx == 920.0
    assert f.log_order[0] == "bakul3_002_000130.png"  # the file's own line order, for legacy CSVs


def test_tof_out_of_range_nan_pitch_and_duplicates(tmp_path):
    names = ["a_000100.png", "a_000130.png", "a_000160.png"]
    for n in names:
        _png(tmp_path / "images" / n)
    log = [format_log_line(names[0], _state(100, 2, 6553)), format_log_line(names[1], _state(130, 400)),
           format_log_line(names[1], _state(999)), format_log_line(names[2], _state(160, 4))]
    (tmp_path / "images" / "myfile.txt").write_text("\n".join(log))
    with pytest.warns(FlightWarning) as rec:
        f = read_flight(tmp_path)
    msgs = " ".join(str(w.message) for w in rec)
    assert "a_000130.png logged more than once" in msgs and "pitch_deg out of range" in msgs
    assert np.isnan(f.tof_cm[0]) and f.tof_cm[1] == 150
    np.testing.assert_allclose(f.height_m, [1.0, 1.3, 1.6])  # the first entry of the duplicate kept
    assert f.pitch_deg[1] == pytest.approx(3.0)  # interpolated from its neighbours
    assert f.interpolated.tolist() == [False, True, False]


def test_frame_without_telemetry_is_interpolated_or_skipped(tmp_path):
    root = _bakul(tmp_path, heights=(100, 130, 160))
    _png(root / "images" / "bakul3_002_000145.png")
    with pytest.warns(FlightWarning, match="bakul3_002_000145.png"):
        f = read_flight(root)
    assert f.images[2] == "bakul3_002_000145.png" and f.height_m[2] == pytest.approx(1.45) and f.interpolated[2]
    with pytest.warns(FlightWarning, match="skipped"):
        f = read_flight(root, missing_telemetry="skip")
    assert "bakul3_002_000145.png" not in f.images


def test_logged_frame_without_image_is_named(tmp_path):
    root = _bakul(tmp_path)
    (root / "images" / "bakul3_002_000130.png").unlink()
    with pytest.warns(FlightWarning, match="bakul3_002_000130.png has no image"):
        f = read_flight(root)
    assert len(f) == 2 and len(f.log_order) == 3


def test_no_frames_and_bad_log_are_clear_errors(tmp_path):
    (tmp_path / "images").mkdir()
    with pytest.raises(FlightError, match="no frames"):
        read_flight(tmp_path)
    with pytest.raises(FlightError, match="does not exist"):
        read_flight(tmp_path / "nope")
    _bakul(tmp_path / "x", log=["ImgName: a.png , {'pitch': __import__('os')}"])
    with pytest.raises(FlightError, match="myfile.txt:1"):
        read_flight(tmp_path / "x")


def test_telemetry_csv_and_sequence_yaml(tmp_path):
    for n in ("f_000100.png", "f_000150.png"):
        _png(tmp_path / "images" / n)
    (tmp_path / "telemetry.csv").write_text(
        "image,time_s,height_m,pitch_deg,roll_deg,yaw_deg,tof_cm\n"
        "f_000150.png,12,1.5,-12.5,0.5,1.0,6553\nf_000100.png,10,1.0,,0,0,120\n")
    (tmp_path / "sequence.yaml").write_text(
        "camera: {width: 640, height: 480, fx: 600, fy: 600, cx: 320, cy: 240}\ndepth_m: 6.5\npitch_offset_deg: -10\n"
        "facade: {width_m: 12, height_m: 9}\n")
    with pytest.warns(FlightWarning, match="pitch_deg missing or invalid for frames \\['f_000100.png'\\]"):
        f = read_flight(tmp_path)
    assert f.telemetry_kind == "telemetry_csv" and f.pitch_is_camera
    assert f.images == ["f_000100.png", "f_000150.png"]
    np.testing.assert_allclose(f.pitch_deg, [-12.5, -12.5])  # the empty reading filled
    assert f.camera.width == 640 and f.depth_m == 6.5 and f.pitch_offset_deg == -10.0
    assert f.facade_size_m == (12.0, 9.0)
    # arguments override sequence.yaml
    with pytest.warns(FlightWarning):
        g = read_flight(tmp_path, camera={"fx": 700.0}, depth_m=7.0, pitch_offset_deg=-11.5)
    assert g.camera.fx == 700.0 and g.camera.width == 640 and g.depth_m == 7.0 and g.pitch_offset_deg == -11.5


def test_raw_state_strings_synchronised_by_time(tmp_path):
    for n in ("v_a.png", "v_b.png"):
        _png(tmp_path / "images" / n)
    (tmp_path / "state.log").write_text(
        "10.0,pitch:0;roll:0;yaw:10;tof:100;h:100;\n"
        "12.0,pitch:2;roll:0;yaw:12;tof:140;h:140;\n"
        "14.0 pitch:2;roll:0;yaw:14;tof:6553;h:180;\n")
    (tmp_path / "frames.csv").write_text("image,time_s\nv_a.png,11.0\nv_b.png,13.5\n")
    f = read_flight(tmp_path, telemetry="state.log", frame_times="frames.csv")
    assert f.telemetry_kind == "raw_state"
    np.testing.assert_allclose(f.height_m, [1.2, 1.7])
    np.testing.assert_allclose(f.pitch_deg, [1.0, 2.0])
    np.testing.assert_allclose(f.time_s, [11.0, 13.5])
    with pytest.raises(FlightError, match="frame timestamps"):
        read_flight(tmp_path, telemetry="state.log")
    out = sync_states(np.array([2.0, 0.0]), {"h": np.array([2.0, np.nan])}, np.array([1.0, 3.0]))
    np.testing.assert_allclose(out["h"], [2.0, 2.0])  # NaN readings ignored, ends clamp


def test_dji_xmp(tmp_path):
    xmp = (b'<x:xmpmeta><rdf:Description drone-dji:RelativeAltitude="+12.30" drone-dji:GimbalPitchDegree="-15.50" '
           b'drone-dji:GimbalRollDegree="+0.00" drone-dji:GimbalYawDegree="+91.20" drone-dji:FlightYawDegree="+88.0">'
           b'<drone-dji:CalibratedFocalLength>2950.5</drone-dji:CalibratedFocalLength><drone-dji:Model>FC</drone-dji:Model>')
    tags = parse_dji_xmp(xmp)
    assert tags["RelativeAltitude"] == 12.3 and tags["GimbalPitchDegree"] == -15.5 and tags["CalibratedFocalLength"] == 2950.5
    assert "Model" not in tags
    for i, alt in enumerate((12.3, 9.1)):
        ok, buf = cv2.imencode(".jpg", np.zeros((30, 40, 3), np.uint8))
        data = buf.tobytes()
        payload = b"http://ns.adobe.com/xap/1.0/\x00" + xmp.replace(b"+12.30", f"{alt:+.2f}".encode())
        app1 = b"\xff\xe1" + (len(payload) + 2).to_bytes(2, "big") + payload  # an XMP APP1 segment
        (tmp_path / f"DJI_{i:04d}.JPG").write_bytes(data[:2] + app1 + data[2:])
    f = read_flight(tmp_path)
    assert f.telemetry_kind == "dji_xmp" and f.pitch_is_camera
    np.testing.assert_allclose(f.height_m, [12.3, 9.1])
    assert f.camera.fx == 2950.5 and (f.camera.width, f.camera.height) == (40, 30)
    assert f.gps is None  # no fix in these tags


def test_dji_xmp_gps_is_the_median_fix_of_the_frames(tmp_path):
    """building.csv's latitude / longitude: the frames' GpsLatitude / GpsLongitude (or DJI's
    GpsLongtitude spelling), the median over frames, a 0, 0 fix (no receiver lock) left out."""
    fixes = ((48.8401, 2.3501, "GpsLongitude"), (48.8403, 2.3505, "GpsLongtitude"), (0.0, 0.0, "GpsLongitude"),
             (48.8402, 2.3502, "GpsLongitude"))
    for i, (lat, lon, key) in enumerate(fixes):
        xmp = (f'<x:xmpmeta><rdf:Description drone-dji:RelativeAltitude="+{3 + i}.0" drone-dji:GpsLatitude="{lat:+.4f}" '
               f'drone-dji:{key}="{lon:+.4f}">').encode()
        ok, buf = cv2.imencode(".jpg", np.zeros((30, 40, 3), np.uint8))
        data = buf.tobytes()
        payload = b"http://ns.adobe.com/xap/1.0/\x00" + xmp
        app1 = b"\xff\xe1" + (len(payload) + 2).to_bytes(2, "big") + payload
        (tmp_path / f"DJI_{i:04d}.JPG").write_bytes(data[:2] + app1 + data[2:])
    f = read_flight(tmp_path)
    assert f.gps == pytest.approx((48.8402, 2.3502))
    assert f.select(np.array([0, 1])).gps == f.gps  # kept by a selection of frames


def test_legacy_and_plain_detection_csvs(tmp_path):
    root = _bakul(tmp_path, heights=(130, 90, 100))  # log order: 130, 90, 100
    f = read_flight(root)
    csv = tmp_path / "legacy.csv"
    csv.write_text("1,2,30,40,50,60,70,80\nnan,nan,nan,nan\n5,6,7,8,nan,nan,nan,nan\n")
    d = read_detections(csv, f)
    assert len(d["bakul3_002_000130.png"]) == 2 and len(d["bakul3_002_00090.png"]) == 0
    np.testing.assert_allclose(d["bakul3_002_000100.png"].boxes, [[5, 6, 7, 8]])
    assert d["bakul3_002_000130.png"].sources.tolist() == ["given", "given"]
    (tmp_path / "short.csv").write_text("1,2,3,4\n")
    with pytest.raises(FlightError, match="1 rows but the telemetry log"):
        read_detections(tmp_path / "short.csv", f)
    (tmp_path / "bad.csv").write_text("1,2,3\n1,2,3,4\n5,6,7,8\n")
    with pytest.raises(FlightError, match="bad.csv:1"):
        read_detections(tmp_path / "bad.csv", f)
    plain = tmp_path / "plain.csv"
    plain.write_text("image,x1,y1,x2,y2,score\nimages/bakul3_002_00090.png,30,40,10,20,0.9\nzzz.png,1,2,3,4,1\n")
    with pytest.warns(FlightWarning, match="zzz.png"):
        d = read_detections(plain, f)
    np.testing.assert_allclose(d["bakul3_002_00090.png"].boxes, [[10, 20, 30, 40]])  # corners ordered
    assert d["bakul3_002_00090.png"].scores[0] == pytest.approx(0.9)


def test_windows_of_unknown_images_are_one_warning(tmp_path):
    """count.py's check_for_frames and read_detections both saw them: count.json got two warnings (issue 15)."""
    from windowcount.pipelines.count_config import read_given_detections

    root = _bakul(tmp_path, heights=(130, 90, 100))
    plain = tmp_path / "plain.csv"
    plain.write_text("image,x1,y1,x2,y2,score\nbakul3_002_00090.png,1,2,30,40,0.9\n"
                     "ghost_1.png,1,2,3,4,1\nghost_2.png,1,2,3,4,1\nghost_2.png,5,6,7,8,1\n")
    for read in (read_detections, read_given_detections):
        f = read_flight(root)
        with pytest.warns(FlightWarning) as caught:
            d = read(plain, f)
        ghost = [w for w in f.warnings if "ghost" in w]
        assert ghost == [f"{plain}: 2 of its 3 images are not frames of the flight (e.g. 'ghost_1.png'); "
                         "their 3 windows ignored"], read.__name__
        assert sum("ghost" in str(w.message) for w in caught) == 1
        assert len(d["bakul3_002_00090.png"]) == 1 and set(d) == set(f.images)


def test_read_detections_is_counts_one_reader(tmp_path):
    """One parse: files that would count 0 windows stop, the recorded warnings come in the order
    count.json had them (unknown images, then non-finite rows), each once per read."""
    from windowcount.detections_csv import DetectionsCSVError

    root = _bakul(tmp_path, heights=(130, 90, 100))
    f = read_flight(root)
    bad = {"empty.csv": ("", "empty file"), "header.csv": ("image,x1,y1,x2,y2\n", r"no windows \(header only\)"),
           "nan.csv": ("nan,nan,nan,nan\n" * 3, "no window in any of its 3 rows"),
           "ghosts.csv": ("ghost.png,1,2,3,4\n", "none of its 1 images is a frame")}
    for name, (text, match) in bad.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(DetectionsCSVError, match=match):
            read_detections(tmp_path / name, f)
    with pytest.raises(FileNotFoundError, match="missing.csv"):
        read_detections(tmp_path / "missing.csv", f)
    assert f.warnings == []
    plain = tmp_path / "plain.csv"
    plain.write_text("image,x1,y1,x2,y2\nbakul3_002_00090.png,nan,2,3,4\nghost.png,1,2,3,4\nbakul3_002_00090.png,1,2,3,4\n")
    with pytest.warns(FlightWarning):
        d = read_detections(plain, f)
    assert f.warnings == [f"{plain}: 1 of its 2 images are not frames of the flight (e.g. 'ghost.png'); their 1 windows ignored",
                          f"{plain}: 1 rows with non-finite boxes ignored (lines [2])"]
    assert list(d) == f.images and len(d["bakul3_002_00090.png"]) == 1


def test_unreadable_frame_is_named(tmp_path):
    root = _bakul(tmp_path)
    (root / "images" / "bakul3_002_000100.png").write_bytes(b"not a png")
    f = read_flight(root)
    with pytest.warns(FlightWarning, match="bakul3_002_000100.png: unreadable"):
        assert load_frame(f, 1) is None
    assert load_frame(f, 0).shape == (6, 8, 3)


def test_real_bakul_flights(shared_data):
    seq = shared_data / "iiith_bakul_uav" / "sample_seq_data"
    for i, n in ((1, 29), (2, 26), (3, 20)):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the real flights read cleanly
            f = read_flight(seq / f"00{i}_new")
        assert len(f) == n and np.all(np.diff(f.height_m) > -0.2)
        d = read_detections(seq / f"coordinatesFromPostProcessing-{i}_new-shufflenet.csv", f)
        assert sum(len(v) for v in d.values()) > 20
    assert f.images[-1] == "bakul3_003_0001000.png" and np.isnan(f.tof_cm[-1])


# ----------------------------------------------------------------------------- broken and absurd files (issue 15)
def _telemetry_root(tmp_path, data: bytes):
    for n in ("f_000100.png", "f_000150.png"):
        _png(tmp_path / "images" / n)
    (tmp_path / "telemetry.csv").write_bytes(data)
    return tmp_path


TELEMETRY = b"image,time_s,height_m,pitch_deg,roll_deg,yaw_deg\nf_000100.png,10,1.0,-10,0,0\nf_000150.png,12,1.5,-10,0,0\n"


def test_telemetry_csv_with_excel_bom_reads(tmp_path):
    f = read_flight(_telemetry_root(tmp_path, b"\xef\xbb\xbf" + TELEMETRY.replace(b"\n", b"\r\n")))
    assert f.telemetry_kind == "telemetry_csv"
    np.testing.assert_allclose(f.height_m, [1.0, 1.5])


def test_telemetry_csv_not_utf8_names_file_and_line(tmp_path):
    root = _telemetry_root(tmp_path, TELEMETRY.replace(b"f_000150.png", b"f_000150\xe9.png"))
    with pytest.raises(FlightError, match=r"telemetry\.csv: line 3: not UTF-8 text at byte \d+") as e:
        read_flight(root)
    assert not isinstance(e.value, UnicodeDecodeError)


def test_csv_that_is_not_telemetry_names_header_and_columns(tmp_path):
    root = _telemetry_root(tmp_path, b"frame,altitude\nf_000100.png,1.0\n")
    with pytest.raises(FlightError, match=r"telemetry\.csv: header \['frame', 'altitude'\] is not a telemetry header.*"
                                          r"image,time_s,height_m,pitch_deg,roll_deg,yaw_deg\[,tof_cm\]"):
        read_flight(root)


def test_telemetry_bad_number_names_line_and_column(tmp_path):
    root = _telemetry_root(tmp_path, TELEMETRY.replace(b"12,1.5", b"12,1,5m"))
    with pytest.raises(FlightError, match=r"telemetry\.csv:3: height_m='1' .*|telemetry\.csv:3: pitch_deg"):
        read_flight(root)
    root = _telemetry_root(tmp_path, TELEMETRY.replace(b"12,1.5", b"12,one"))
    with pytest.raises(FlightError, match=r"telemetry\.csv:3: height_m='one' is not a number"):
        read_flight(root)


def test_endless_telemetry_is_refused_not_read_forever(tmp_path):
    for n in ("f_000100.png", "f_000150.png"):
        _png(tmp_path / "images" / n)
    with pytest.raises(FlightError, match=r"/dev/zero: is not a regular file \(a FIFO, socket or device\)"):
        read_flight(tmp_path, telemetry="/dev/zero")


def test_oversized_telemetry_file_is_refused(tmp_path, monkeypatch):
    from windowcount import text_io

    monkeypatch.setattr(text_io, "MAX_TEXT_BYTES", 1000)
    root = _telemetry_root(tmp_path, TELEMETRY + b"f_000150.png,12,1.5,-10,0,0\n" * 100)
    with pytest.raises(FlightError, match=r"telemetry\.csv: larger than .*expected a text file"):
        read_flight(root)
    (root / "telemetry.csv").unlink()
    _bakul(root / "b")
    (root / "b" / "images" / "myfile.txt").write_text(
        "\n".join(format_log_line(f"bakul3_002_000{h}.png", _state(h)) for h in range(100, 130)))
    with pytest.raises(FlightError, match=r"myfile\.txt: larger than"):
        read_flight(root / "b")


def test_myfile_with_bom_reads_and_bad_bytes_name_the_line(tmp_path):
    root = _bakul(tmp_path)
    log = root / "images" / "myfile.txt"
    data = log.read_bytes()
    log.write_bytes(b"\xef\xbb\xbf" + data)
    assert len(read_flight(root)) == 3
    lines = data.split(b"\n")
    lines[1] = lines[1].replace(b"bakul3", b"bakul\xff3")
    log.write_bytes(b"\n".join(lines))
    with pytest.raises(FlightError, match=r"myfile\.txt: line 2: not UTF-8 text"):
        read_flight(root)


@pytest.mark.parametrize("text, msg", [
    ("camera: {width: 640\ndepth_m: 6\n", r"sequence\.yaml: invalid YAML at line \d+, column \d+"),
    ("depth_m: !!python/object/apply:os.system ['echo hi']\n", r"sequence\.yaml: invalid YAML at line 1, column 10.*"
                                                                r"python/object/apply:os\.system"),
    ("- 1\n- 2\n", r"sequence\.yaml: expected a mapping"),
    ("[" * 5000, r"sequence\.yaml: (invalid YAML|YAML nested too deeply)"),
])
def test_sequence_yaml_errors_name_the_file(tmp_path, text, msg):
    root = _bakul(tmp_path)
    (root / "sequence.yaml").write_text(text)
    with pytest.raises(FlightError, match=msg) as e:
        read_flight(root)
    assert type(e.value) is FlightError


def test_sequence_yaml_bom_and_bad_bytes(tmp_path):
    root = _bakul(tmp_path)
    (root / "sequence.yaml").write_bytes(b"\xef\xbb\xbfdepth_m: 6.5\n")
    assert read_flight(root).depth_m == 6.5
    (root / "sequence.yaml").write_bytes(b"depth_m: 6.5\n# caf\xe9\n")
    with pytest.raises(FlightError, match=r"sequence\.yaml: line 2: not UTF-8 text"):
        read_flight(root)


def test_raw_state_log_and_frame_times_errors_name_the_line(tmp_path):
    for n in ("v_a.png", "v_b.png"):
        _png(tmp_path / "images" / n)
    (tmp_path / "frames.csv").write_bytes(b"\xef\xbb\xbfimage,time_s\r\nv_a.png,11.0\r\nv_b.png,13.5\r\n")  # Excel's CSV
    (tmp_path / "state.log").write_text("10.0,pitch:0;roll:0;yaw:10;tof:100;h:100;\n1e,pitch:2;h:140;\n")
    with pytest.raises(FlightError, match=r"state\.log:2: time_s '1e' is not a number"):
        read_flight(tmp_path, telemetry="state.log", frame_times="frames.csv")
    (tmp_path / "state.log").write_bytes(b"10.0,pitch:0;h:100;\n12.0,pitch:2;h:140;\xff\n")
    with pytest.raises(FlightError, match=r"state\.log: line 2: not UTF-8 text"):
        read_flight(tmp_path, telemetry="state.log", frame_times="frames.csv")
    (tmp_path / "state.log").write_text("10.0,pitch:0;h:100;\n12.0,pitch:2;h:140;\n")
    f = read_flight(tmp_path, telemetry="state.log", frame_times="frames.csv")
    np.testing.assert_allclose(f.height_m, [1.2, 1.4])


def test_frame_over_the_pixel_limit_is_skipped_naming_both_sizes(tmp_path, monkeypatch):
    root = _bakul(tmp_path)
    f = read_flight(root)
    monkeypatch.setenv("WINDOWCOUNT_MAX_IMAGE_PIXELS", "40")
    with pytest.warns(FlightWarning, match=r"bakul3_002_000100\.png: 8x6 = 48 pixels, over the limit of 40 pixels"):
        assert load_frame(f, 1) is None


def test_truncated_frame_is_skipped_with_the_reason(tmp_path):
    root = _bakul(tmp_path)
    p = root / "images" / "bakul3_002_000100.png"
    cv2.imwrite(str(p), np.random.default_rng(0).integers(0, 256, (6, 8, 3), dtype=np.uint8))
    p.write_bytes(p.read_bytes()[:-20])
    f = read_flight(root)
    with pytest.warns(FlightWarning, match=r"bakul3_002_000100\.png: truncated PNG"):
        assert load_frame(f, 1) is None


# ----------------------------------------------------------------------------- fuzz: telemetry CSV
def _mutate(data: bytes, rng) -> bytes:
    tokens = [b",", b"\n", b"\r", b'"', b"nan", b"inf", b"1e999", b"-", b".", b"\xff", b"\x00", b"image", b"height_m",
              b"\xef\xbb\xbf", b" ", b"9" * 40]
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        n, op, i = len(b), rng.randrange(5), rng.randrange(len(b) + 1)
        if op == 0 and n:
            b[min(i, n - 1)] = rng.randrange(256)
        elif op == 1:
            b[i:i] = rng.choice(tokens)
        elif op == 2:
            del b[i:i + rng.randint(1, 12)]
        elif op == 3:
            j = min(n, i + rng.randint(1, 30))
            b[j:j] = b[i:j]
        else:
            del b[i:]
    return bytes(b)


def test_fuzz_telemetry_csv(tmp_path):
    import random

    root = _telemetry_root(tmp_path, TELEMETRY)
    rng = random.Random(19)
    read = 0
    for _ in range(250):
        (root / "telemetry.csv").write_bytes(_mutate(TELEMETRY, rng))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                read_flight(root)
            read += 1
        except FlightError as e:  # the documented error, naming the file (or the flight folder)
            assert type(e) is FlightError and str(root) in str(e), e
    assert 10 < read < 240


@pytest.mark.parametrize("tail", ["", "EOL", "EOLEOLEOL"])
@pytest.mark.parametrize("eol", ["\n", "\r\n"])
def test_detections_of_a_flight_keep_the_last_row_whatever_the_file_ends_with(tmp_path, eol, tail):
    """count.py detections=FILE: no final newline, CRLF, trailing blank lines: every row is read."""
    root = _bakul(tmp_path, heights=(130, 90, 100))  # log order: 130, 90, 100
    f = read_flight(root)
    end = tail.replace("EOL", eol)
    plain = tmp_path / "plain.csv"
    plain.write_bytes(eol.join(["image,x1,y1,x2,y2,score,source", "bakul3_002_00090.png,1,2,3,4,0.5,model",
                                "bakul3_002_000130.png,5,6,7,8,0.25,model",
                                "bakul3_002_00090.png,10,20,30,40,0.75,template"]).encode() + end.encode())
    d = read_detections(plain, f)
    assert {k: len(v) for k, v in d.items()} == {"bakul3_002_00090.png": 2, "bakul3_002_000100.png": 0,
                                                  "bakul3_002_000130.png": 1}
    np.testing.assert_array_equal(d["bakul3_002_00090.png"].boxes, [[1, 2, 3, 4], [10, 20, 30, 40]])
    assert d["bakul3_002_00090.png"].scores.tolist() == [0.5, 0.75]
    assert d["bakul3_002_00090.png"].sources.tolist() == ["model", "template"]
    # the earlier system's form: one row per log line, the last one is frame 100's
    legacy = tmp_path / "legacy.csv"
    legacy.write_bytes(eol.join(["1,2,30,40,50,60,70,80", "nan,nan,nan,nan", "5,6,7,8,nan,nan,nan,nan"]).encode()
                       + end.encode())
    d = read_detections(legacy, f)
    assert {k: len(v) for k, v in d.items()} == {"bakul3_002_00090.png": 0, "bakul3_002_000100.png": 1,
                                                  "bakul3_002_000130.png": 2}
    np.testing.assert_array_equal(d["bakul3_002_000100.png"].boxes, [[5, 6, 7, 8]])
    assert f.warnings == []


def test_rows_given_twice_count_once_with_a_warning(tmp_path):
    """Every detection row twice (a concatenated or re-exported CSV): each window once, and said."""
    root = _bakul(tmp_path, heights=(130, 90, 100))
    f = read_flight(root)
    rows = ["bakul3_002_00090.png,1,2,30,40,0.9,model", "bakul3_002_00090.png,50,2,80,40,0.8,model",
            "bakul3_002_000130.png,5,6,37,48,0.7,model"]
    plain = tmp_path / "twice.csv"
    plain.write_text("image,x1,y1,x2,y2,score,source\n" + "\n".join(rows + rows) + "\n")
    with pytest.warns(FlightWarning, match="3 rows repeat an earlier row exactly"):
        d = read_detections(plain, f)
    assert len(d["bakul3_002_00090.png"]) == 2 and len(d["bakul3_002_000130.png"]) == 1
    assert any("lines [5, 6, 7]" in w for w in f.warnings)
    once = tmp_path / "once.csv"  # two windows of one frame with the same box but other scores: both kept
    once.write_text("image,x1,y1,x2,y2,score\nbakul3_002_00090.png,1,2,30,40,0.9\nbakul3_002_00090.png,1,2,30,40,0.5\n")
    assert len(read_detections(once, read_flight(root))["bakul3_002_00090.png"]) == 2


def test_confident_nonsense_in_sequence_yaml_is_a_named_error(tmp_path):
    """A typo in sequence.yaml (depht_m), fx in millimetres, depth in kilometres: named errors, not a
    flight counted with a default or a camera 200 times too wide."""
    root = _bakul(tmp_path, heights=(130, 90, 100))
    cases = [("depht_m: 3.0\n", r"unknown key 'depht_m'; did you mean depth_m\?"),
             ("camera: {width: 960, height: 720, fx: 4.6, fy: 4.6}\n", r"camera.fx=4.6 .* a focal length in millimetres\?"),
             ("camera: {widht: 960}\n", r"unknown key camera.widht; did you mean camera.width\?"),
             ("depth_m: 0.007\n", r"depth_m=0.007 .* under 0.5 m from the facade: a distance in kilometres\? give metres \(7\)")]
    for text, said in cases:
        (root / "sequence.yaml").write_text(text)
        with pytest.raises(FlightError, match=said):
            read_flight(root)
    (root / "sequence.yaml").write_text("depth_m: 7.0\ncamera: {fx: 920.0}\nfacade: {width_m: 10, height_m: 12}\n")
    assert read_flight(root).depth_m == 7.0


def test_boxes_as_xywh_and_boxes_outside_the_frame_are_said(tmp_path):
    from windowcount.detections_csv import DetectionsCSVError

    root = _bakul(tmp_path, heights=(130, 90, 100))
    f = read_flight(root)  # 960 x 720 frames
    xywh = tmp_path / "xywh.csv"  # x, y, w, h under a corners header: x2 < x1 in most rows
    xywh.write_text("image,x1,y1,x2,y2\n" + "".join(f"bakul3_002_00090.png,{x},{300},{60},{80}\n" for x in (200, 400, 600)))
    with pytest.raises(FlightError, match=r"3 of 3 rows have x2 < x1 or y2 < y1 \(e.g. line 2\): boxes written as x, y, width"):
        read_detections(xywh, f)
    mixed = tmp_path / "mixed.csv"
    mixed.write_text("image,x1,y1,x2,y2\nbakul3_002_00090.png,10,20,40,60\nbakul3_002_00090.png,5000,20,5040,60\n"
                     "bakul3_002_00090.png,900,20,2000,60\nbakul3_002_000130.png,80,20,50,60\n")
    with pytest.warns(FlightWarning):
        d = read_detections(mixed, f)
    assert len(d["bakul3_002_00090.png"]) == 2 and len(d["bakul3_002_000130.png"]) == 1  # one slipped row reordered
    assert any("1 boxes lie wholly outside the 960x720 frames (lines [3])" in w for w in f.warnings)
    assert any("1 boxes reach beyond the 960x720 frames" in w and "lines [4]" in w for w in f.warnings)
    assert DetectionsCSVError


def test_a_pitch_log_in_hundredths_of_a_degree_is_a_named_error(tmp_path):
    """One reading out of range is a glitch (interpolated, warned); most of them is another unit."""
    for n in ("a_0001.png", "a_0002.png", "a_0003.png"):
        _png(tmp_path / "images" / n)
    rows = "".join(f"a_000{k + 1}.png,{k},{1 + k},{-1150 - k},0,0\n" for k in range(3))
    (tmp_path / "telemetry.csv").write_text("image,time_s,height_m,pitch_deg,roll_deg,yaw_deg\n" + rows)
    with pytest.raises(FlightError, match=r"pitch_deg out of \[-90, 90\] in 3 of 3 readings \(e.g. -1152\): pitch_deg in "
                                          r"hundredths of a degree\? expected degrees"):
        read_flight(tmp_path)
    one = rows.replace("-1151", "-11.5").replace("-1152", "-11.0").replace("-1150", "-12.0")
    (tmp_path / "telemetry.csv").write_text("image,time_s,height_m,pitch_deg,roll_deg,yaw_deg\n" + one.replace("-11.0", "-1100"))
    with pytest.warns(FlightWarning, match="pitch_deg out of range"):
        assert np.isfinite(read_flight(tmp_path).pitch_deg).all()  # a single glitch: interpolated
