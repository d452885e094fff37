"""Run folders: a command's --out folder is its own while it runs.

Every command that writes into `--out DIR` claims the folder before it writes: it takes the
lock `DIR/.grounded-run` (`perception.locking`), holds it until it ends and leaves in it
the record of the run (its command line, pid, when it started and ended, its exit code).
Another command given the same DIR is refused with exit code 2:

- while a command runs there, always, even with --overwrite (their files would interleave);
- when DIR holds the files of an earlier run (finished, or killed), or files that no
  grounded run wrote, unless --overwrite is given; then the new run's files replace those
  of the same name and the others stay.

A missing or empty folder is fine. A run that ends having written nothing (bad input found
after the claim) leaves the folder as it found it. `grounded demo` without --out writes into
a new folder named by the time (runs/20260101-120000, then -2, -3 ... within one second).
"""

import argparse
import atexit
import contextlib
import dataclasses
import os
import time
from pathlib import Path

from executor.commands.usage import UserError
from perception.locking import FileLock, LockTimeout, describe_holder

RUN_LOCK = ".grounded-run"
# The --out default that stands for a new folder named by the time (`grounded demo`).
TIMESTAMPED = "runs/<timestamp>"
_SHOWN_NAMES = 4
# Where claim_out keeps the folder it claimed for a command's arguments.
_CLAIMED = "_claimed_out"


class RunFolderTaken(UserError):
    """--out names a folder another run is using or has used."""


@dataclasses.dataclass(eq=False)
class _Claim:
    path: Path
    lock: FileLock
    created: bool
    before: dict[str, tuple[int, int, int]]


_claims: list[_Claim] = []
_at_exit = False


def claim_out(args: argparse.Namespace) -> Path:
    """Claim the command's `--out` folder (`args.out`, `args.overwrite`) for this run.

    A command may call this more than once (e.g. before teaching, and before executing
    what it was given): the first call claims the folder, the others return it.

    Returns:
        The folder (for `runs/<timestamp>`, the new one chosen).

    Raises:
        UserError: the folder is in use by a running command, or holds files of an earlier
            run or of something else and --overwrite was not given, or is not a folder.
    """
    claimed = getattr(args, _CLAIMED, None)
    if claimed is None:
        claimed = _claim_out(args)
        setattr(args, _CLAIMED, claimed)
    return claimed


def _claim_out(args: argparse.Namespace) -> Path:
    overwrite = bool(getattr(args, "overwrite", False))
    if str(args.out) == TIMESTAMPED:
        base = Path(time.strftime("runs/%Y%m%d-%H%M%S"))
        for k in range(1, 100):
            try:
                return claim(base if k == 1 else base.with_name(f"{base.name}-{k}"))
            except RunFolderTaken:
                continue
        raise UserError(f"every folder {base}, {base}-2 ... {base}-99 is taken; give --out DIR")
    return claim(Path(args.out), overwrite=overwrite)


def claim(path: Path, *, overwrite: bool = False) -> Path:
    """Claim `path` as this run's output folder (see the module docstring); the claim ends
    with `release_claims`, or when the process ends."""
    if path.exists() and not path.is_dir():
        raise UserError(f"--out {path} is a file; give a folder to write into")
    created = not path.exists()
    try:
        path.mkdir(parents=True, exist_ok=True)
        lock = FileLock(path / RUN_LOCK, timeout=0, quiet_stale=True)
        lock.acquire()
    except LockTimeout as err:
        raise RunFolderTaken(
            f"--out {path} is in use by a running command, {describe_holder(err.holder)}; wait for it to "
            "finish or give another --out (--overwrite does not take a folder from a running command)"
        ) from None
    except PermissionError as err:
        raise UserError(f"--out {path}: cannot write there ({err.strerror}); give a folder you can write to") from None
    before = _listing(path)
    if before and not overwrite:
        if lock.previous is None:
            problem = f"already holds files that no grounded run wrote ({_names(before)})"
        elif lock.stale:
            problem = (f"holds the files of a run that did not finish ({describe_holder(lock.previous)}; killed or "
                       f"crashed): {_names(before)}")
        else:
            problem = f"holds the results of an earlier run ({_finished(lock.previous)}): {_names(before)}"
        lock.release_restoring()
        raise RunFolderTaken(
            f"--out {path} {problem}; pass --overwrite to write into it anyway (files of the same name are "
            "replaced, the others stay), or give another --out"
        )
    global _at_exit
    if not _at_exit:
        # For claims made outside `executor.cli.main`, which releases them itself.
        atexit.register(release_claims, None)
        _at_exit = True
    _claims.append(_Claim(path, lock, created, before))
    return path


def release_claims(exit_code: int | None) -> None:
    """End this process's claims: record the exit code, or, for a run that wrote nothing,
    leave the folder as it was found (`executor.cli.main` calls this as a command ends)."""
    while _claims:
        c = _claims.pop()
        if _listing(c.path) == c.before:
            c.lock.release_restoring()
            if c.created:
                # A folder another process wrote into meanwhile stays.
                with contextlib.suppress(OSError):
                    c.path.rmdir()
        else:
            c.lock.release(exit_code=exit_code)


def _listing(path: Path) -> dict[str, tuple[int, int, int]]:
    """What a run changes in its folder: each entry's inode, size and modification time."""
    out = {}
    try:
        entries = list(os.scandir(path))
    except FileNotFoundError:
        return {}
    for entry in entries:
        if entry.name == RUN_LOCK:
            continue
        try:
            st = entry.stat(follow_symlinks=False)
        except FileNotFoundError:
            continue
        out[entry.name] = (st.st_ino, st.st_size, st.st_mtime_ns)
    return out


def _names(listing: dict[str, tuple[int, int, int]]) -> str:
    names = sorted(listing)
    shown = ", ".join(names[:_SHOWN_NAMES])
    return shown + (f" and {len(names) - _SHOWN_NAMES} more" if len(names) > _SHOWN_NAMES else "")


def _finished(record: dict) -> str:
    text = f"'{record.get('command') or 'a grounded command'}', pid {record.get('pid', '?')}"
    if isinstance(record.get("released"), (int, float)):
        text += ", finished " + time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(record["released"]))
    if record.get("exit_code") is not None:
        text += f" with exit code {record['exit_code']}"
    return text
