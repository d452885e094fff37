"""Atomic writes: the written file gets the permissions a file written in place would have."""

import os
import stat

import pytest

from perception.files import (
    remove_stale_temporaries,
    write_bytes_atomic,
    write_json_atomic,
    write_text_atomic,
)


def _mode(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.fixture
def umask():
    """Set the process's umask for one test, and put the old one back."""
    old = os.umask(0o022)
    os.umask(old)
    yield os.umask
    os.umask(old)


@pytest.mark.parametrize("mask, expected", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
@pytest.mark.parametrize("writer", [write_text_atomic, write_bytes_atomic, write_json_atomic])
def test_a_new_file_gets_0666_less_the_umask(tmp_path, umask, mask, expected, writer):
    umask(mask)
    path = tmp_path / "out.json"
    content = {write_text_atomic: "{}", write_bytes_atomic: b"{}", write_json_atomic: {}}[writer]
    writer(path, content)
    assert _mode(path) == expected


def test_a_replaced_file_keeps_its_mode(tmp_path, umask):
    umask(0o022)
    path = tmp_path / "lib.json"
    path.write_text("old")
    path.chmod(0o660)
    write_text_atomic(path, "new")
    assert path.read_text() == "new" and _mode(path) == 0o660


def test_stale_temporaries_of_one_file_are_removed_and_no_other(tmp_path):
    path = tmp_path / "lib.json"
    write_text_atomic(path, "{}")
    leftovers = [tmp_path / ".lib.json.abc123.tmp", tmp_path / ".lib.json.x_y.tmp"]
    others = [tmp_path / ".other.json.abc.tmp", tmp_path / "lib.json.lock"]
    for p in leftovers + others:
        p.write_text("half")
    assert sorted(remove_stale_temporaries(path)) == sorted(leftovers)
    assert all(p.exists() for p in others) and path.read_text() == "{}"
