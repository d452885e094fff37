"""Advisory file locks for the files that several processes update at once.

Atomic writes (`perception.files`) keep every file whole, but a read-modify-write of a
shared file (the concept library, a dataset cache entry) is safe only when the writers take
turns: each holds the lock while it re-reads the file, changes it and writes it back.

A lock is a file of its own beside what it guards (`lib.json.lock` for `lib.json`), locked
with `fcntl.flock`. The kernel drops a flock when its process ends, however it ends
(SIGKILL included), so a dead holder never blocks anyone. The lock file also keeps a record
of its holder (pid, host, command, since when), so that a process that waits can say for
whom, and of its release: a record that was never marked released is the mark of a holder
that died holding the lock, and the next holder says so. A holder may remove the lock file
as it lets go (`release(remove=True)`, for locks of many short-lived files): a process that
was waiting on the removed file finds, once it has the flock, that the path no longer names
that file, and takes the lock of the path's new file instead, so two never hold one lock.

POSIX only (fcntl). On NFS, flock works between the clients of Linux 2.6.12 and later.
"""

import fcntl
import json
import os
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any, Self, TextIO

# A process that waits longer than this says so (once), naming the holder.
NOTICE_AFTER_S = 1.0
POLL_S = 0.05

_held = threading.local()


class LockTimeout(TimeoutError):
    """The lock stayed held by another process for longer than the caller would wait.

    Attributes:
        path: the lock file.
        holder: the holder's record (pid, host, command, since), when it could be read.
    """

    def __init__(self, path: Path, holder: dict[str, Any] | None, waited: float) -> None:
        self.path = path
        self.holder = holder
        self.waited = waited
        super().__init__(f"{path} is held by {describe_holder(holder)}; gave up after {waited:.0f} s")


def lock_path(path: str | os.PathLike) -> Path:
    """The lock file that guards `path` (`lib.json` -> `lib.json.lock`)."""
    target = Path(path)
    return target.with_name(target.name + ".lock")


def describe_holder(record: dict[str, Any] | None) -> str:
    """'pid 4242 (grounded teach --task T1 ...) since 12:03:05' for a holder's record."""
    if not record or "pid" not in record:
        return "another process"
    text = f"pid {record['pid']}"
    if record.get("host") and record["host"] != socket.gethostname():
        text += f" on {record['host']}"
    if record.get("command"):
        text += f" ({record['command']})"
    if isinstance(record.get("since"), (int, float)):
        text += " since " + time.strftime("%H:%M:%S", time.localtime(record["since"]))
    return text


def read_record(path: str | os.PathLike) -> dict[str, Any] | None:
    """The record in a lock file; None when there is none (no file, empty, or unreadable)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    return _parse_record(text)


def _parse_record(text: str | None) -> dict[str, Any] | None:
    try:
        record = json.loads(text) if text and text.strip() else None
    except json.JSONDecodeError:
        return None
    return record if isinstance(record, dict) else None


def _read_fd(fd: int) -> str:
    chunks = []
    offset = 0
    while chunk := os.pread(fd, 65536, offset):
        chunks.append(chunk)
        offset += len(chunk)
    return b"".join(chunks).decode("utf-8", errors="replace")


class FileLock:
    """An exclusive advisory lock on a lock file, waited for with a notice.

    Use it as a context manager, or `acquire()` / `release()`. Not reentrant: acquiring
    without a timeout a lock this thread already holds raises RuntimeError instead of
    waiting for itself (with a timeout, it times out).

    Attributes:
        path: the lock file (created when missing, with 0666 less the umask).
        previous: the record found in the lock file on acquiring it: the last holder's.
        previous_text: that record as it was written (None when the file was new or empty).
        waited_for: the record of the holder this process last saw while it waited (None
            when it did not wait).
        stale: whether that holder died holding it (its record was never marked released).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        timeout: float | None = None,
        why: str = "",
        stale_note: str = "",
        notice_after: float = NOTICE_AFTER_S,
        stream: TextIO | None = None,
        quiet_stale: bool = False,
    ) -> None:
        """Args:
            path: the lock file (see `lock_path` for the one beside a file).
            timeout: give up after this many seconds (LockTimeout); None waits as long as
                the holder lives, 0 does not wait.
            why: said after the waiting notice (e.g. "it records the same dataset").
            stale_note: said after the notice that a dead holder left the lock (what
                that means for the guarded file).
            notice_after: seconds of waiting before the notice.
            stream: where notices go (default sys.stderr).
            quiet_stale: do not print the dead-holder notice (the caller reports it).
        """
        self.path = Path(path)
        self.timeout = timeout
        self.why = why
        self.stale_note = stale_note
        self.notice_after = notice_after
        self.stream = stream
        self.quiet_stale = quiet_stale
        self.previous: dict[str, Any] | None = None
        self.stale = False
        self.previous_text: str | None = None
        self.waited_for: dict[str, Any] | None = None
        self._fd: int | None = None
        self._record: dict[str, Any] = {}
        self._noticed = False

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> Self:
        """Take the lock, waiting for another holder; returns self.

        Raises:
            LockTimeout: another process held it for longer than `timeout`.
            RuntimeError: this thread holds it already, and there is no timeout.
        """
        key = str(self.path.resolve())
        held = _held_paths()
        if key in held and self.timeout is None:
            raise RuntimeError(f"{self.path} is already held by this thread; a nested acquire would wait forever")
        start = time.monotonic()
        self._noticed = False
        while True:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                self._wait(fd, start)
                # A lock file removed (see `release_restoring`) after this process opened it
                # is not the one the next process will open: lock the current one instead.
                try:
                    current = os.path.samestat(os.fstat(fd), os.stat(self.path))
                except FileNotFoundError:
                    current = False
                if current:
                    break
            except BaseException:
                os.close(fd)
                raise
            os.close(fd)
        self._fd = fd
        held.add(key)
        self.previous_text = _read_fd(fd) or None
        self.previous = _parse_record(self.previous_text)
        self.stale = self.previous is not None and "released" not in self.previous
        if self.stale and not self.quiet_stale:
            note = f"; {self.stale_note}" if self.stale_note else ""
            print(f"{self.path}: taking over the lock of {describe_holder(self.previous)}, which ended without "
                  f"releasing it (killed or crashed){note}", file=self.stream or sys.stderr, flush=True)
        self._record = {"pid": os.getpid(), "host": socket.gethostname(), "command": _command(),
                        "since": round(time.time(), 3)}
        self._write_record(self._record)
        return self

    def _wait(self, fd: int, start: float) -> None:
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return
            except BlockingIOError:
                pass
            waited = time.monotonic() - start
            self.waited_for = read_record(self.path) or self.waited_for
            if self.timeout is not None and waited >= self.timeout:
                raise LockTimeout(self.path, self.waited_for, waited)
            if not self._noticed and waited >= self.notice_after:
                self._noticed = True
                why = f": {self.why}" if self.why else ""
                print(f"waiting for {self.path} held by {describe_holder(self.waited_for)}{why} ...",
                      file=self.stream or sys.stderr, flush=True)
            time.sleep(POLL_S)

    def update_record(self, **fields: Any) -> None:
        """Add fields to the holder's record (JSON values), e.g. what it is doing."""
        if self._fd is None:
            raise RuntimeError(f"{self.path} is not held")
        self._record.update(fields)
        self._write_record(self._record)

    def release(self, *, remove: bool = False, **fields: Any) -> None:
        """Let the lock go: mark the record released (with `fields` added), or remove the
        lock file (`remove`; see the module docstring)."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            if remove:
                self.path.unlink(missing_ok=True)
            else:
                self._write_record({**self._record, **fields, "released": round(time.time(), 3)}, fd)
        finally:
            _held_paths().discard(str(self.path.resolve()))
            # Closing the descriptor drops the flock.
            os.close(fd)

    def release_restoring(self) -> None:
        """Let the lock go and put back the record found on acquiring it (`previous_text`),
        or remove the lock file when there was none: for a holder that changed nothing and
        should leave no trace."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        text = self.previous_text
        try:
            if text is None:
                self.path.unlink(missing_ok=True)
            else:
                os.ftruncate(fd, 0)
                os.pwrite(fd, text.encode("utf-8"), 0)
        finally:
            _held_paths().discard(str(self.path.resolve()))
            os.close(fd)

    def _write_record(self, record: dict[str, Any], fd: int | None = None) -> None:
        fd = self._fd if fd is None else fd
        data = (json.dumps(record) + "\n").encode("utf-8")
        # In place (the locked file must stay the same file); a reader that catches it half
        # written only loses the holder's name from a message.
        os.ftruncate(fd, 0)
        os.pwrite(fd, data, 0)

    def __enter__(self) -> Self:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def _held_paths() -> set[str]:
    if not hasattr(_held, "paths"):
        _held.paths = set()
    return _held.paths


def _command() -> str:
    """This process's command line, shortened for messages."""
    argv = list(sys.argv)
    if argv:
        argv[0] = Path(argv[0]).name
    text = " ".join(argv)
    return text if len(text) <= 120 else text[:117] + "..."
