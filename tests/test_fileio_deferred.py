"""fileio.deferred_sync: the fsync and rename of each atomic write beside the caller
(issue 18, speed of ``track``'s exports), with write_atomic's files, order and errors."""
from __future__ import annotations

import os
import threading

import pytest

from thermaltrack.fileio import deferred_sync, new_file_mode, write_atomic


def test_the_files_are_write_atomics(tmp_path):
    (tmp_path / "b.txt").write_text("old")
    os.chmod(tmp_path / "b.txt", 0o640)  # a replaced file keeps its mode, as write_atomic's
    with deferred_sync():
        a = write_atomic(tmp_path / "a.txt", "alpha")
        b = write_atomic(tmp_path / "b.txt", b"beta")
        c = write_atomic(tmp_path / "sub" / "c.txt", "\u00e9", encoding="utf-8")
    assert (a.read_text(), b.read_bytes(), c.read_text(encoding="utf-8")) == ("alpha", b"beta", "\u00e9")
    assert a.stat().st_mode & 0o7777 == new_file_mode() and b.stat().st_mode & 0o7777 == 0o640
    assert not list(tmp_path.rglob(".*.tmp"))
    assert not [t for t in threading.enumerate() if t.name.startswith("commit ")]  # all ended


def test_a_failed_file_stops_the_ones_after_it_and_is_raised(tmp_path):
    # the second destination is a folder: its rename fails; the first is written, the
    # third not (serially it would never have been written), no temporary file is left
    (tmp_path / "two").mkdir()
    with pytest.raises(OSError):
        with deferred_sync():
            write_atomic(tmp_path / "one", "1")
            write_atomic(tmp_path / "two", "2")
            write_atomic(tmp_path / "three", "3")
    assert (tmp_path / "one").read_text() == "1" and (tmp_path / "two").is_dir()
    assert not (tmp_path / "three").exists()
    assert not list(tmp_path.glob(".*.tmp"))


def test_an_error_of_the_caller_still_commits_what_was_written(tmp_path):
    with pytest.raises(ValueError, match="formatting failed"):
        with deferred_sync():
            write_atomic(tmp_path / "done", "x")
            raise ValueError("formatting failed")
    assert (tmp_path / "done").read_text() == "x" and not list(tmp_path.glob(".*.tmp"))


def test_outside_the_context_and_in_other_threads_it_is_the_plain_write(tmp_path):
    seen = []
    with deferred_sync():
        t = threading.Thread(target=lambda: seen.append(write_atomic(tmp_path / "other", "o").read_text()))
        t.start()
        t.join()
    assert seen == ["o"]  # written and renamed before the other thread's call returned
    write_atomic(tmp_path / "after", "a")
    assert (tmp_path / "after").read_text() == "a"
