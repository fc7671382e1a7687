"""Outputs that can never destroy a file: every way a write can go wrong, on real files, FIFOs and devices."""

import errno
import os
import threading

import pytest

from tracker.exceptions import OutputError
from tracker.files import check_output, output_file, write_output

from helpers import run, tle_text


def test_a_new_file_appears_whole(tmp_path):
    target = tmp_path / "out.txt"
    write_output(target, "hello\n")
    assert target.read_text() == "hello\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]
    assert oct(target.stat().st_mode & 0o777) != oct(0o600)  # an ordinary file, not mkstemp's 0600


def test_an_existing_file_keeps_its_mode_and_is_replaced_whole(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    os.chmod(target, 0o640)
    write_output(target, b"new")
    assert target.read_bytes() == b"new" and target.stat().st_mode & 0o777 == 0o640


@pytest.mark.parametrize("error", [errno.ENOSPC, errno.EROFS, errno.EACCES])
def test_a_failing_write_leaves_the_old_file_and_no_temporary(tmp_path, error):
    target = tmp_path / "out.bin"
    target.write_bytes(b"previous")
    with pytest.raises(OutputError) as info:
        with output_file(target) as stream:
            stream.write(b"partial")
            raise OSError(error, os.strerror(error))
    assert str(info.value) == f"{target}: cannot write: {os.strerror(error)}"
    assert target.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]


def test_an_error_of_the_writer_itself_propagates_and_leaves_nothing(tmp_path):
    target = tmp_path / "out.bin"
    with pytest.raises(KeyboardInterrupt):
        with output_file(target) as stream:
            stream.write(b"partial")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_a_read_error_of_another_file_is_not_called_an_output_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        with output_file(tmp_path / "out.bin"):
            open(tmp_path / "missing.input")
    assert list(tmp_path.iterdir()) == []


def test_a_rename_that_fails_is_an_output_error(tmp_path, monkeypatch):
    target = tmp_path / "out.bin"

    def refuse(source, destination):
        raise PermissionError(errno.EACCES, "Permission denied", str(destination))

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OutputError, match="cannot write: Permission denied"):
        write_output(target, b"x")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("make, message", [
    (lambda d: d / "no" / "such" / "out.mcap", "cannot write: no such folder"),
    (lambda d: d, "cannot write: it is a directory"),
    (lambda d: (d / "file.txt").write_text("x") and d / "file.txt" / "out.mcap", "is not a folder"),
])
def test_refused_before_any_work(tmp_path, make, message):
    target = make(tmp_path)
    with pytest.raises(OutputError, match=message):
        check_output(target)


def test_a_read_only_folder_is_refused(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    os.chmod(folder, 0o500)
    try:
        if os.access(folder, os.W_OK):  # root ignores permissions: nothing to test
            pytest.skip("running as a user who can write anywhere")
        with pytest.raises(OutputError, match="permission denied"):
            check_output(folder / "out.mcap")
    finally:
        os.chmod(folder, 0o700)


def test_a_symlink_is_followed_and_stays_a_link(tmp_path):
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    write_output(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == "new"
    dangling = tmp_path / "dangling.txt"
    dangling.symlink_to(tmp_path / "target-to-be.txt")
    write_output(dangling, "made")
    assert dangling.is_symlink() and (tmp_path / "target-to-be.txt").read_text() == "made"


def test_a_fifo_is_written_through_and_stays_a_fifo(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    received = []
    reader = threading.Thread(target=lambda: received.append(open(fifo, "rb").read()))
    reader.start()
    write_output(fifo, b"through the pipe")
    reader.join(10)
    assert received == [b"through the pipe"]
    assert os.path.exists(fifo) and not fifo.is_file()


def test_a_character_device_is_written_through_never_replaced():
    write_output("/dev/null", b"discarded")
    assert not os.path.isfile("/dev/null")
    if os.path.exists("/dev/full"):
        with pytest.raises(OutputError, match="/dev/full: cannot write: No space left on device"):
            write_output("/dev/full", b"x" * 100_000)
        assert not os.path.isfile("/dev/full")


def test_the_same_file_as_an_input_is_refused(tmp_path):
    source = tmp_path / "in.tle"
    source.write_text("x")
    with pytest.raises(OutputError, match="is the same file as the input"):
        check_output(source, inputs=[source])
    link = tmp_path / "alias.tle"
    link.symlink_to(source)
    with pytest.raises(OutputError, match="is the same file as the input"):
        check_output(link, inputs=[source])
    check_output(tmp_path / "other.tle", inputs=[source, None, tmp_path / "missing"])


# --- every command that writes a file -----------------------------------------------------------

@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from tracker.cli.main import main

    path = tmp_path_factory.mktemp("rec") / "pass.mcap"
    with pytest.raises(SystemExit) as info:
        main(["plan", "--start", "2026-12-14T00:00:00Z", "--rate", "2", "--out", str(path)])
    assert info.value.code == 0
    return path


@pytest.mark.parametrize("command", ["plan", "export", "tle", "tolerances"])
@pytest.mark.parametrize("where, message", [
    ("{d}/missing/out", "cannot write: no such folder"),
    ("{d}", "cannot write: it is a directory"),
])
def test_every_writing_command_fails_cleanly(tmp_path, capsys, recording, command, where, message):
    target = where.replace("{d}", str(tmp_path))
    args = {
        "plan": ["plan", "--start", "2026-12-14T00:00:00Z", "--rate", "2", "--out", target],
        "export": ["export", str(recording), "--csv", target],
        "tle": ["tle", "synth", "--altitude-km", "350", "--inclination-deg", "51.6", "--epoch",
                "2026-12-14T00:00:00Z", "--out", target],
        "tolerances": ["tolerances", "--grid", "12,4", "--plot", target],
    }[command]
    code, out, err = run(capsys, *args)
    assert code == 2, err
    assert err.startswith("tracker: error: ") and message in err and err.count("\n") == 1
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_export_onto_its_own_recording_is_refused(tmp_path, capsys, recording):
    copy = tmp_path / "x.mcap"
    copy.write_bytes(recording.read_bytes())
    code, _, err = run(capsys, "export", str(copy), "--csv", str(copy))
    assert code == 2 and "is the same file as the input" in err
    assert copy.read_bytes() == recording.read_bytes()


def test_plan_onto_its_own_element_set_is_refused(tmp_path, capsys):
    tle = tmp_path / "sat.tle"
    tle.write_text(tle_text())
    code, _, err = run(capsys, "plan", "--tle", str(tle), "--start", "2026-12-14T00:00:00Z", "--out", str(tle))
    assert code == 2 and "is the same file as the input" in err
    assert tle.read_text() == tle_text()


def test_plan_to_dev_null_and_a_fifo(tmp_path, capsys):
    code, out, _ = run(capsys, "plan", "--start", "2026-12-14T00:00:00Z", "--rate", "2", "--out", "/dev/null")
    assert code == 0 and "Wrote /dev/null (" in out
    assert not os.path.isfile("/dev/null")
    fifo = tmp_path / "stream.mcap"
    os.mkfifo(fifo)
    received = []
    reader = threading.Thread(target=lambda: received.append(open(fifo, "rb").read()))
    reader.start()
    code, _, _ = run(capsys, "plan", "--start", "2026-12-14T00:00:00Z", "--rate", "2", "--out", str(fifo))
    reader.join(30)
    assert code == 0 and received and received[0][:8] == b"\x89MCAP0\r\n"
    assert not fifo.is_file()
