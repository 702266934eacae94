"""Atomic output writing: rename on success, nothing left on failure, normal permissions."""

import os
from pathlib import Path

import pytest

from gpmpc.atomic import atomic_path, atomic_write_text, current_umask


def test_success_replaces_and_failure_keeps_the_old_file(tmp_path):
    target = tmp_path / "sub" / "table.md"
    atomic_write_text(target, "v1")
    assert target.read_text() == "v1"
    assert oct(target.stat().st_mode & 0o777) == oct(0o666 & ~current_umask())
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash")
    assert target.read_text() == "v1"
    assert sorted(p.name for p in target.parent.iterdir()) == ["table.md"]


def test_signals_are_held_back_while_a_temporary_file_is_handed_over():
    """SIGTERM inside signals_deferred() is delivered when the block ends, not while it runs."""
    import signal

    from gpmpc.atomic import signals_deferred

    seen = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: seen.append(signum))
    try:
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            assert seen == []
        assert seen == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_signals_are_held_back_when_another_thread_could_take_them():
    """With other threads alive the kernel may hand SIGTERM/SIGINT to any of them (a thread's signal mask cannot hold
    it back); the deferral still holds both until the block ends, then delivers each once to the earlier handler."""
    import signal
    import threading

    from gpmpc.atomic import signals_deferred

    stop = threading.Event()
    helper = threading.Thread(target=stop.wait)
    helper.start()
    seen = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: seen.append(signum))
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)  # whatever an earlier test left there
    try:
        with pytest.raises(KeyboardInterrupt):
            with signals_deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                os.kill(os.getpid(), signal.SIGTERM)
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(1000):  # give a handler every chance to run early
                    pass
                assert seen == []
        assert seen == [signal.SIGTERM]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
        stop.set()
        helper.join()


def test_a_log_writer_that_fails_while_opening_leaves_no_temporary_file(tmp_path, monkeypatch):
    """__exit__ does not run when __enter__ fails (e.g. a SIGTERM while the header is written): __enter__ cleans up."""
    from mcap.writer import Writer

    from gpmpc.logs.writer import LogWriter

    def interrupted(self, *args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(Writer, "start", interrupted)
    with pytest.raises(KeyboardInterrupt):
        with LogWriter(tmp_path / "run.mcap"):
            pass
    assert list(tmp_path.iterdir()) == []


def test_an_output_group_replaces_its_outputs_together_or_not_at_all(tmp_path):
    """Inside output_group() nothing is renamed until the block ends; an error anywhere keeps every old file."""
    from gpmpc.atomic import output_group
    from gpmpc.logs.reader import read_log
    from gpmpc.logs.writer import LogWriter

    a, b, log = tmp_path / "a.csv", tmp_path / "b.md", tmp_path / "run.mcap"
    atomic_write_text(a, "old a")
    atomic_write_text(b, "old b")
    with pytest.raises(RuntimeError), output_group():
        atomic_write_text(a, "new a")
        assert a.read_text() == "old a"  # written, not yet in place
        with LogWriter(log) as w:
            w.write("/x", 0.0, {"v": 1.0})
        assert not log.exists()
        raise RuntimeError("late failure")
    assert (a.read_text(), b.read_text()) == ("old a", "old b")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.md"]  # no temporary file, no new log
    with output_group():
        atomic_write_text(a, "new a")
        with output_group():  # a group inside a group joins it
            atomic_write_text(b, "new b")
        assert b.read_text() == "old b"
        with LogWriter(log) as w:
            w.write("/x", 0.0, {"v": 2.0})
    assert (a.read_text(), b.read_text()) == ("new a", "new b")
    assert read_log(log).topics["/x"]["v"].tolist() == [2.0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.md", "run.mcap"]


def test_a_signal_while_a_group_is_renamed_waits_for_the_whole_set(tmp_path):
    """SIGTERM raised during the group's renames (here: from inside the first rename) is delivered after the last."""
    import signal

    import gpmpc.atomic as atomic

    seen, real_replace = [], os.replace
    paths = [tmp_path / f"{k}.txt" for k in range(3)]

    def replace_then_signal(src, dst):
        real_replace(src, dst)
        if Path(dst) == paths[0]:
            os.kill(os.getpid(), signal.SIGTERM)
        seen.append(("renamed", Path(dst).name))

    previous = signal.signal(signal.SIGTERM, lambda signum, frame: seen.append(("signal", signum)))
    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(atomic.os, "replace", replace_then_signal)
            with atomic.output_group():
                for k, p in enumerate(paths):
                    atomic_write_text(p, str(k))
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert seen == [("renamed", "0.txt"), ("renamed", "1.txt"), ("renamed", "2.txt"), ("signal", signal.SIGTERM)]
    assert [p.read_text() for p in paths] == ["0", "1", "2"]


def test_outside_group_writes_at_once_and_survives_the_groups_error(tmp_path):
    from gpmpc.atomic import output_group, outside_group

    with pytest.raises(RuntimeError), output_group():
        atomic_write_text(tmp_path / "grouped.csv", "discarded")
        with outside_group():
            atomic_write_text(tmp_path / "missing.csv", "kept")
        assert (tmp_path / "missing.csv").read_text() == "kept"
        raise RuntimeError("no usable runs")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["missing.csv"]
