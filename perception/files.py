"""Reading and writing the product's JSON files: clear errors, atomic writes.

Every file the product writes goes through `write_json_atomic` or `write_text_atomic`: the
content is written to a temporary file in the same folder, flushed to disk and renamed
over the target, so a crash or a full disk never leaves a half-written file behind and an
existing file is either kept whole or replaced whole. The file gets the permissions a file
written in place would have: an existing target's mode, else 0666 less the umask.

For tests only: with GROUNDED_TEST_PAUSE_WRITE=NAME=SECONDS in the environment, a write of a
file named NAME pauses for SECONDS after the first half of its content is in the temporary
file (so a test can kill the writer in the middle of writing, e.g. `lib.json=30`).
"""

import glob
import json
import math
import os
import stat
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt


class DataFormatError(ValueError):
    """A data file (or in-memory document) that does not match its format.

    The message names the file, the field (as a path like `demonstrations[3].start`) and
    the problem, so the user can find and fix it.
    """

    def __init__(self, field: str, problem: str, *, path: str | os.PathLike | None = None) -> None:
        self.field = field
        self.problem = problem
        self.path = None if path is None else str(path)
        super().__init__(self._message())

    def _message(self) -> str:
        where = f"{self.path}: " if self.path else ""
        return f"{where}{self.field}: {self.problem}"

    def with_path(self, path: str | os.PathLike) -> "DataFormatError":
        return DataFormatError(self.field, self.problem, path=path)


TEST_PAUSE_ENV = "GROUNDED_TEST_PAUSE_WRITE"


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write `text` to `path` atomically (temporary file + fsync + rename)."""
    return _write_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` atomically (temporary file + fsync + rename)."""
    return _write_atomic(path, data)


def _write_atomic(path: str | os.PathLike, data: bytes) -> Path:
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        # mkstemp makes the file 0600; a file written in place would keep the target's mode,
        # or get 0666 less the umask when new.
        try:
            mode = stat.S_IMODE(target.stat().st_mode)
        except FileNotFoundError:
            mode = 0o666 & ~_umask()
        os.fchmod(fd, mode)
        with os.fdopen(fd, "wb") as f:
            pause = _test_pause(target.name)
            if pause:
                f.write(data[: len(data) // 2])
                f.flush()
                time.sleep(pause)
                f.write(data[len(data) // 2:])
            else:
                f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def remove_stale_temporaries(path: str | os.PathLike) -> list[Path]:
    """Remove the temporary files that writers of `path` killed mid-write left beside it.

    Only call this while holding the lock every writer of `path` holds (see
    `perception.locking`): a temporary file of a live writer would be removed too.

    Returns:
        The files removed.
    """
    target = Path(path)
    removed = []
    for leftover in target.parent.glob(f".{glob.escape(target.name)}.*.tmp"):
        leftover.unlink(missing_ok=True)
        removed.append(leftover)
    return removed


def _umask() -> int:
    """The process's umask, read without changing it where the system allows (os.umask can
    only be read by setting it, which would briefly change it for every thread)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _test_pause(name: str) -> float:
    """Seconds to pause in the middle of writing a file named `name` (tests only; see the
    module docstring)."""
    setting = os.environ.get(TEST_PAUSE_ENV, "")
    wanted, _, seconds = setting.rpartition("=")
    if not wanted or wanted != name:
        return 0.0
    try:
        return max(0.0, float(seconds))
    except ValueError:
        return 0.0


def write_json_atomic(path: str | os.PathLike, document: Any) -> Path:
    """Serialise `document` (plain JSON types; NaN and inf are refused) and write it atomically."""
    text = json.dumps(document, indent=1, allow_nan=False, default=_json_default)
    return write_text_atomic(path, text + "\n")


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} {value!r:.60} as JSON")


def read_json(path: str | os.PathLike, *, what: str) -> Any:
    """Read a JSON file; a missing or malformed file raises DataFormatError naming it.

    Args:
        path: the file.
        what: what the file should hold, for the message (e.g. "dataset").
    """
    p = Path(path)
    if not p.exists():
        raise DataFormatError("file", f"no such {what} file (check the path)", path=p)
    if not p.is_file():
        raise DataFormatError("file", f"expected a {what} file, found a folder", path=p)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise DataFormatError("file", f"cannot read the {what}: {err}", path=p) from None
    if not text.strip():
        raise DataFormatError("file", f"the {what} file is empty", path=p)
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise DataFormatError(
            f"line {err.lineno} column {err.colno}",
            f"not valid JSON ({err.msg}); the {what} file is corrupt or truncated",
            path=p,
        ) from None


def check_keys(
    data: Any, where: str, *, required: tuple[str, ...], optional: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Check that `data` is an object holding `required` keys and no unknown ones."""
    if not isinstance(data, dict):
        raise DataFormatError(where, f"expected an object, got {_short(data)}")
    for key in required:
        if key not in data:
            raise DataFormatError(f"{where}.{key}" if where else key, "missing field")
    unknown = set(data) - set(required) - set(optional)
    if unknown:
        allowed = ", ".join(required + optional)
        raise DataFormatError(where or "document", f"unknown keys {sorted(unknown)} (allowed: {allowed})")
    return data


def check_vector(value: Any, where: str, *, dim: int | None = None) -> npt.NDArray[np.float64]:
    """A finite float vector (a number counts as a vector of one) of the expected dimension."""
    if isinstance(value, bool) or value is None:
        raise DataFormatError(where, f"expected numbers, got {_short(value)}")
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError):
        raise DataFormatError(where, f"expected numbers, got {_short(value)}") from None
    if arr.ndim != 1:
        raise DataFormatError(where, f"expected a flat list of numbers, got shape {arr.shape}")
    if dim is not None and arr.shape[0] != dim:
        raise DataFormatError(where, f"expected {dim} values, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise DataFormatError(where, f"values must be finite, got {arr.tolist()}")
    return arr


def check_number(value: Any, where: str, *, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DataFormatError(where, f"expected a number, got {_short(value)}")
    if not math.isfinite(value) or not lo <= value <= hi:
        raise DataFormatError(where, f"expected a finite number in [{lo}, {hi}], got {value!r}")
    return float(value)


def check_str(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise DataFormatError(where, f"expected a string, got {_short(value)}")
    return value


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
