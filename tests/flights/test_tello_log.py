import pytest

from windowcount.flights.tello_log import (
    TelloLogError,
    format_log_line,
    parse_log_line,
    parse_raw_state,
    read_tello_log,
    write_tello_log,
)


def test_reads_real_bakul_logs(shared_data):
    for n, count in (("001", 29), ("002", 26), ("003", 20)):
        frames = read_tello_log(shared_data / f"iiith_bakul_uav/sample_seq_data/{n}_new/images/myfile.txt")
        assert len(frames) == count
        assert all(f.image.endswith(".png") for f in frames)
        assert all({"pitch", "roll", "yaw", "h", "tof"} <= set(f.state) for f in frames)
        hs = [f.state["h"] for f in frames]
        assert 50 <= min(hs) and max(hs) <= 1200


def test_round_trip_write_read(tmp_path):
    state = {"pitch": 1.0, "roll": -2.0, "yaw": 128.0, "tof": 6553.0, "h": 120.0, "baro": 634.41, "agz": -981.0}
    write_tello_log(tmp_path / "myfile.txt", [("a_000120.png", state), ("a_000150.png", dict(state, h=150.0))])
    frames = read_tello_log(tmp_path / "myfile.txt")
    assert [f.image for f in frames] == ["a_000120.png", "a_000150.png"]
    assert frames[0].state == state and frames[1].state["h"] == 150.0
    assert "'h': 120," in format_log_line("x.png", state)  # integers written as the Tello does


def test_errors_name_file_and_line(tmp_path):
    p = tmp_path / "myfile.txt"
    p.write_text("ImgName: a.png , {'h': 100}\nImgName: b.png , {'h': __import__('os')}\n")
    with pytest.raises(TelloLogError, match=r"myfile.txt:2"):
        read_tello_log(p)
    with pytest.raises(TelloLogError, match="not a number"):
        parse_log_line("ImgName: a.png , {'h': 'x'}")
    with pytest.raises(TelloLogError, match="expected"):
        parse_log_line("garbage")
    with pytest.raises(FileNotFoundError):
        read_tello_log(tmp_path / "none.txt")


def test_raw_state_string():
    s = parse_raw_state("pitch:1;roll:0;yaw:-3;vgx:0;tof:6553;h:120;baro:634.41;agz:-981.00;\r\n")
    assert s["h"] == 120 and s["tof"] == 6553 and s["agz"] == -981.0
    with pytest.raises(TelloLogError):
        parse_raw_state("pitch=1")
