"""The output folder of a task: checked for writing first, an earlier run's own files removed, nothing else."""
import logging
import os
import re
import tempfile

import pytest

from windowcount.pipelines.output_folder import check_writable, describe_removed, prepare_output_folder, remove_owned


def files_in(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file() or p.is_symlink())


def test_check_writable_makes_the_folder_and_names_what_is_in_the_way(tmp_path):
    assert check_writable(tmp_path / "a" / "b") == tmp_path / "a" / "b" and (tmp_path / "a" / "b").is_dir()
    assert not any((tmp_path / "a" / "b").iterdir())  # the probe file is gone
    (tmp_path / "f").write_text("x")
    for out in (tmp_path / "f", tmp_path / "f" / "sub" / "out"):
        with pytest.raises(NotADirectoryError) as e:
            check_writable(out)
        assert e.value.strerror == f"{tmp_path / 'f'} is a file, not a folder"
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "images").write_text("x")
    with pytest.raises(NotADirectoryError, match="images is a file, not a folder"):
        check_writable(tmp_path / "o", folders=["images"])
    (tmp_path / "o" / "count.json").mkdir()
    with pytest.raises(IsADirectoryError, match="count.json is a folder where the file count.json is written"):
        check_writable(tmp_path / "o", files=["count.json"])


def test_no_permission_is_named(tmp_path, monkeypatch):
    def refused(*a, **k):  # as a folder without write permission answers (root is never refused)
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refused)
    with pytest.raises(PermissionError) as e:
        check_writable(tmp_path)
    assert e.value.strerror == f"no permission to create files in {tmp_path}"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_a_read_only_folder_is_not_writable(tmp_path):
    (tmp_path / "ro").mkdir(mode=0o500)
    with pytest.raises(SystemExit, match=r"predict: output_dir .*ro is not writable \(no permission"):
        prepare_output_folder("predict", tmp_path / "ro")


def test_remove_owned_takes_only_what_the_task_names(tmp_path):
    out = tmp_path / "out"
    for name in ("metrics.json", "notes.txt", "predictions_a.json", "predictions.csv", "worst/01_x.png",
                 "worst/mine.png", "images/sub/a.png", "images/b.png", "input.png"):
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text("x")
    (out / "table1.md").mkdir()  # a folder with an owned name: left
    (tmp_path / "outside.png").write_text("x")
    (out / "link.png").symlink_to(tmp_path / "outside.png")
    removed = remove_owned(out, ["metrics.json", "absent.json", "table1.md", "../outside.png", "link.png",
                                 "images/sub/a.png", "images/b.png", "input.png"],
                           ["predictions_*.json", "worst/[0-9][0-9]_*.png"], keep=[out / "input.png"])
    assert removed == ["metrics.json", "link.png", "images/sub/a.png", "images/b.png", "predictions_a.json",
                       "worst/01_x.png"]
    assert (tmp_path / "outside.png").is_file()  # the link went, not its target
    assert files_in(out) == ["input.png", "notes.txt", "predictions.csv", "worst/mine.png"]
    assert not (out / "images").exists() and (out / "table1.md").is_dir()  # emptied folders go; others stay
    assert remove_owned(tmp_path / "none", ["metrics.json"]) == []


def test_files_reached_through_a_link_to_elsewhere_are_not_removed(tmp_path):
    elsewhere = tmp_path / "photos"
    elsewhere.mkdir()
    (elsewhere / "a.png").write_text("a user's photo")
    out = tmp_path / "out"
    out.mkdir()
    (out / "images").symlink_to(elsewhere)
    assert remove_owned(out, ["images/a.png"]) == [] and (elsewhere / "a.png").is_file()


def test_describe_removed():
    assert describe_removed([]) == "nothing"
    assert describe_removed(["count.json"]) == "count.json"
    assert describe_removed(["a.json", "b.csv", "images/x.png", "images/s/y.png", "worst/01.png"]) == \
        "a.json, b.csv, 2 files under images/ and 1 file under worst/"


def test_prepare_output_folder_stops_naming_the_folder_and_logs_what_it_removed(tmp_path, caplog):
    (tmp_path / "f").write_text("x")
    with pytest.raises(SystemExit, match=re.escape(f"evaluate: output_dir {tmp_path / 'f'} is not writable "
                                                   f"({tmp_path / 'f'} is a file, not a folder); give output_dir=DIR")):
        prepare_output_folder("evaluate", tmp_path / "f")
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "metrics.json").write_text("old")
    with caplog.at_level(logging.INFO, logger="evaluate"):
        assert prepare_output_folder("evaluate", tmp_path / "o", ["metrics.json", "table1.md"]) == ["metrics.json"]
    assert "removed metrics.json of an earlier run" in caplog.text


def test_a_staged_run_replaces_the_earlier_files_only_when_it_succeeds(tmp_path):
    """No lost results: a rerun that fails (or is interrupted) leaves the earlier good run as it was,
    a run that succeeds replaces exactly the files a run owns; the user's own files stay."""
    from windowcount.pipelines.output_folder import LOCK_NAME, staged_output

    out = tmp_path / "out"
    out.mkdir()
    (out / "count.json").write_text("good")
    (out / "report").mkdir()
    (out / "report" / "frame_0001.jpg").write_text("old picture")
    (out / "mine.txt").write_text("not the task's")
    names, patterns = ("count.json", "unique_windows.csv"), ("report/frame_*.jpg",)
    for fail in (ValueError("bad input"), KeyboardInterrupt(), SystemExit("count: bad depth_m")):
        with pytest.raises(type(fail)):
            with staged_output("count", out, names, patterns) as stage:
                (stage / "unique_windows.csv").write_text("half of a new run")
                raise fail
        assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == [
            "count.json", "mine.txt", "report", "report/frame_0001.jpg"]  # untouched: no staging, no lock left
        assert (out / "count.json").read_text() == "good"
    with staged_output("count", out, names, patterns) as stage:
        assert stage.parent == out and stage.name.startswith(".run-") and (out / LOCK_NAME).is_file()
        (stage / "count.json").write_text("new")
        (stage / "report").mkdir()
        (stage / "report" / "frame_0002.jpg").write_text("new picture")
        assert (out / "count.json").read_text() == "good"  # the earlier result stays until this one is whole
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == [
        "count.json", "mine.txt", "report", "report/frame_0002.jpg"]
    assert (out / "count.json").read_text() == "new"


def test_two_runs_into_one_folder_the_second_is_refused(tmp_path):
    import os
    import subprocess
    import sys

    from windowcount.pipelines.output_folder import LOCK_NAME, staged_output

    out = tmp_path / "out"
    with staged_output("count", out, ("count.json",)):
        with pytest.raises(SystemExit, match=rf"output_dir {out} is in use by another run \(count, pid {os.getpid()}\)"):
            # the same lock seen from a second process: a live pid holds it
            code = (f"from windowcount.pipelines.output_folder import staged_output\n"
                    f"with staged_output('predict', {str(out)!r}, ('x',)): pass\n")
            r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
            raise SystemExit(r.stderr.strip().splitlines()[-1])
    # a lock left by a killed run (its pid is gone) is taken over, its staging folder removed
    (out / LOCK_NAME).write_text("999999999 count 2026-01-01T00:00:00\n")
    (out / ".run-999999999").mkdir()
    (out / ".run-999999999" / "count.json").write_text("half")
    with staged_output("count", out, ("count.json",)) as stage:
        (stage / "count.json").write_text("whole")
    assert sorted(p.name for p in out.iterdir()) == ["count.json"] and (out / "count.json").read_text() == "whole"


def test_a_swap_killed_half_way_is_put_back_at_the_next_run(tmp_path):
    from windowcount.pipelines.output_folder import staged_output

    out = tmp_path / "out"
    (out / ".previous-999999999").mkdir(parents=True)
    (out / ".previous-999999999" / "count.json").write_text("the earlier good run")
    with pytest.raises(RuntimeError):
        with staged_output("count", out, ("count.json",)):
            raise RuntimeError("this run fails too")
    assert (out / "count.json").read_text() == "the earlier good run"
    assert sorted(p.name for p in out.iterdir()) == ["count.json"]


def test_a_staged_run_never_sets_aside_a_path_leaving_the_folder(tmp_path):
    """The same owned files as remove_owned: a name with .. (e.g. from an earlier run's record) stays put."""
    from windowcount.pipelines.output_folder import staged_output

    out = tmp_path / "out"
    out.mkdir()
    (tmp_path / "outside.json").write_text("not the task's")
    with staged_output("predict", out, ("../outside.json", str(tmp_path / "outside.json"))) as stage:
        (stage / "predict.json").write_text("{}")
    assert (tmp_path / "outside.json").read_text() == "not the task's"
    assert sorted(p.name for p in out.iterdir()) == ["predict.json"]
