"""Reading and writing the product's JSON files: clear errors, atomic writes.

Every file the product writes goes through `write_json_atomic` or `write_text_atomic`: the
content is written to a temporary file in the same folder, flushed to disk and renamed
over the target, so a crash or a full disk never leaves a half-written file behind and an
existing file is either kept whole or replaced whole.
"""

import json
import math
import os
import tempfile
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


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write `text` to `path` atomically (temporary file + fsync + rename)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` atomically (temporary file + fsync + rename)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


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
