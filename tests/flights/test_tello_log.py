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


# ----------------------------------------------------------------------------- broken input (issue 15)
@pytest.mark.parametrize("line", [
    "ImgName: a.png , {[1]: 2}",            # unhashable key: TypeError inside literal_eval
    "ImgName: a.png , {'h': " + "9" * 400 + "}",   # an int beyond float range
    "ImgName: a.png , {'h': " + "9" * 5000 + "}",  # beyond Python's int digit limit
    "ImgName: a.png , {'h': (" * 300 + ")" * 300 + "}",  # nested deeper than the parser allows
])
def test_state_dict_errors_are_tello_log_errors(line):
    with pytest.raises(TelloLogError, match=r"x:1: .*expected ImgName") as e:
        parse_log_line(line, "x:1")
    assert type(e.value) is TelloLogError


def test_log_with_bom_reads_and_bad_bytes_name_the_line(tmp_path):
    p = tmp_path / "myfile.txt"
    p.write_bytes(b"\xef\xbb\xbfImgName: a.png , {'h': 100}\r\nImgName: b.png , {'h': 110}\r\n")
    assert [f.image for f in read_tello_log(p)] == ["a.png", "b.png"]
    p.write_bytes(b"ImgName: a.png , {'h': 100}\nImgName: b\xff.png , {'h': 110}\n")
    with pytest.raises(TelloLogError, match=r"myfile\.txt: line 2: not UTF-8 text"):
        read_tello_log(p)


def test_endless_log_is_refused():
    with pytest.raises(TelloLogError, match=r"/dev/zero: is not a regular file \(a FIFO, socket or device\)"):
        read_tello_log("/dev/zero")


def _mutate(text: str, rng) -> str:
    tokens = ["{", "}", "[", "]", "(", ")", ":", ";", ",", "'", '"', "nan", "1e999", "-", ".", "\\", "ImgName:", " ",
              "9" * 30, "9" * 400, "__import__('os')", "{1: 2}", "[1]", "{[1]: ", "True", "None", "\x00"]
    s = list(text)
    for _ in range(rng.randint(1, 4)):
        n, op, i = len(s), rng.randrange(4), rng.randrange(len(s) + 1)
        if op == 0 and n:
            s[min(i, n - 1)] = chr(rng.randrange(32, 127))
        elif op == 1:
            s[i:i] = list(rng.choice(tokens))
        elif op == 2:
            del s[i:i + rng.randint(1, 10)]
        else:
            del s[i:]
    return "".join(s)


def test_fuzz_log_lines_and_state_strings(tmp_path):
    import random

    rng = random.Random(20)
    line = format_log_line("bakul3_001_000100.png", {"pitch": 1.0, "roll": 0.0, "yaw": 128.0, "tof": 138.0, "h": 100.0,
                                                    "baro": 634.41, "agz": -981.0})
    state = "pitch:1;roll:0;yaw:-3;vgx:0;tof:6553;h:120;baro:634.41;agz:-981.00;"
    ok = 0
    for _ in range(1500):
        for fn, text in ((parse_log_line, line), (parse_raw_state, state)):
            try:
                fn(_mutate(text, rng), "f:1")
                ok += 1
            except TelloLogError as e:
                assert type(e) is TelloLogError and "f:1" in str(e), e
    assert 100 < ok < 2900
    p = tmp_path / "myfile.txt"
    for _ in range(100):  # whole files: lines mutated, dropped, duplicated
        lines = [_mutate(line, rng) if rng.random() < 0.3 else line for _ in range(5)]
        p.write_text("\n".join(lines))
        try:
            read_tello_log(p)
        except TelloLogError as e:
            assert type(e) is TelloLogError and str(p) in str(e), e
