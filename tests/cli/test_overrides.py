"""The command line's options checked before Hydra runs (cli.overrides): a typo names the keys
meant, a key added with + that nothing reads is refused, the documented + keys still work, an
output folder under a file is named."""
import pytest
from windowcount.cli.main import run_task
from windowcount.cli.overrides import check_overrides


def test_a_mistyped_key_names_the_closest_ones_and_never_advises_plus():
    msg = check_overrides("count", ["flights/f1", "scor_threshold=0.3"])
    assert msg.startswith("scor_threshold=0.3: 'scor_threshold' is no key of count's config; did you mean score_threshold")
    assert "+scor" not in msg
    assert "did you mean mapping.fusion" in check_overrides("count", ["mapping.fusio=false"])
    assert "did you mean data.split" in check_overrides("train", ["data=cmp", "data.splt=val"])  # a group's keys too


def test_a_plus_key_nothing_reads_is_refused_and_the_documented_ones_pass():
    assert check_overrides("count", ["+conf=0.9"]).startswith("+conf=0.9: 'conf' would add a key that nothing in count's config reads")
    for ok in (["+predict.window_px=40"], ["+detector.codec.decoder=corners"], ["mapping=paper", "mapping.storey_overlap=0.4"],
               ["score_threshold=0.3", "hydra.run.dir=x", "-m"], ["data=combined", "data.split=val"]):
        task = "train" if ok[0].startswith("data") else "count"
        assert check_overrides(task, ok) is None, ok
    assert check_overrides("export", ["+codec.center_threshold=0.1", "out=x"]) is None


def test_an_output_folder_under_a_file_is_named(tmp_path):
    f = tmp_path / "some_file"
    f.write_text("x")
    msg = check_overrides("count", [f"output_dir={f / 'out'}"])
    assert msg == f"output_dir {f / 'out'} is under {f}, a file, not a folder; give output_dir=DIR a folder"
    assert check_overrides("count", [f"output_dir={tmp_path / 'new' / 'out'}"]) is None


def test_run_task_stops_with_the_message(capsys):
    assert run_task("count", ["flights/f1", "scor_threshold=0.3"]) == 2
    assert "windowcount count: scor_threshold=0.3: " in capsys.readouterr().err
