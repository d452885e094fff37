"""The advisory file lock: one holder at a time, a notice for who waits, and a holder that
dies never blocks anyone."""

import io
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from perception.locking import FileLock, LockTimeout, lock_path, read_record

# Only a guard against a hang.
PATIENCE_S = 120.0
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _eventually(condition, what: str) -> None:
    deadline = time.monotonic() + PATIENCE_S
    while not condition():
        assert time.monotonic() < deadline, f"never saw {what}"
        time.sleep(0.02)


def test_the_lock_file_sits_beside_what_it_guards(tmp_path):
    assert lock_path(tmp_path / "lib.json") == tmp_path / "lib.json.lock"


def test_a_second_holder_waits_says_for_whom_and_then_gets_it(tmp_path):
    path = tmp_path / "lib.json.lock"
    notices = io.StringIO()
    order = []
    with FileLock(path):
        waiter = FileLock(path, why="it updates the same library", notice_after=0.1, stream=notices)

        def take() -> None:
            with waiter:
                order.append("second")

        thread = threading.Thread(target=take)
        thread.start()
        _eventually(lambda: "waiting for" in notices.getvalue(), "the waiting notice")
        order.append("first")
    thread.join(PATIENCE_S)
    assert order == ["first", "second"]
    text = notices.getvalue()
    assert text.count("\n") == 1
    assert f"waiting for {path} held by pid {os.getpid()}" in text and ": it updates the same library ..." in text
    assert read_record(path)["released"] and not waiter.stale


def test_a_lock_held_too_long_times_out_naming_the_holder(tmp_path):
    path = tmp_path / "x.lock"
    with FileLock(path):
        box = []
        thread = threading.Thread(target=lambda: box.append(pytest.raises(LockTimeout, FileLock(path, timeout=0).acquire)))
        thread.start()
        thread.join(PATIENCE_S)
    assert box and f"held by pid {os.getpid()}" in str(box[0].value)


def test_acquiring_a_lock_this_thread_holds_is_an_error_not_a_deadlock(tmp_path):
    path = tmp_path / "x.lock"
    with FileLock(path):
        with pytest.raises(RuntimeError, match="already held by this thread"):
            FileLock(path).acquire()
        with pytest.raises(LockTimeout):
            FileLock(path, timeout=0).acquire()


def test_a_holder_killed_with_sigkill_blocks_nobody_and_is_named(tmp_path):
    path = tmp_path / "lib.json.lock"
    code = ("import sys, time; from perception.locking import FileLock; FileLock(sys.argv[1]).acquire(); "
            "print('held', flush=True); time.sleep(600)")
    holder = subprocess.Popen([sys.executable, "-c", code, str(path)], stdout=subprocess.PIPE, text=True,
                              env={**os.environ, "PYTHONPATH": ROOT})
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(LockTimeout):
            FileLock(path, timeout=0).acquire()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(PATIENCE_S)
    notices = io.StringIO()
    # A timeout only so that a broken lock fails the test instead of hanging it.
    lock = FileLock(path, timeout=PATIENCE_S, stale_note="the file is whole", stream=notices).acquire()
    try:
        assert lock.stale and lock.previous["pid"] == holder.pid
        assert notices.getvalue() == (
            f"{path}: taking over the lock of pid {holder.pid} (-c {path}) since "
            f"{time.strftime('%H:%M:%S', time.localtime(lock.previous['since']))}, which ended without releasing it "
            "(killed or crashed); the file is whole\n"
        )
    finally:
        lock.release()
    # Released properly, it is not stale for the next one.
    again = FileLock(path, timeout=0).acquire()
    assert not again.stale
    again.release()


def test_a_claim_that_changed_nothing_puts_the_old_record_back(tmp_path):
    path = tmp_path / ".grounded-run"
    first = FileLock(path).acquire()
    first.release(exit_code=0)
    before = path.read_text()
    second = FileLock(path).acquire()
    assert second.previous["exit_code"] == 0
    second.release_restoring()
    assert path.read_text() == before
    fresh = FileLock(tmp_path / "new.lock").acquire()
    fresh.release_restoring()
    assert not (tmp_path / "new.lock").exists()


def test_a_lock_file_removed_as_it_is_released_still_lets_one_holder_in_at_a_time(tmp_path):
    path = tmp_path / "entry.json.lock"
    counter = tmp_path / "counter"
    counter.write_text("0")

    def work() -> None:
        for _ in range(40):
            lock = FileLock(path).acquire()
            try:
                value = int(counter.read_text())
                time.sleep(0.001)
                counter.write_text(str(value + 1))
            finally:
                lock.release(remove=True)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(PATIENCE_S)
    assert int(counter.read_text()) == 4 * 40 and not path.exists()
