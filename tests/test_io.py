"""Atomic output files: the permissions an ordinary write would give, not mkstemp's 0600."""

import os
import stat

import pytest

from dtl_jax import _io

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX permission bits")
UMASKS = [0o022, 0o077, 0o002]


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture(params=UMASKS, ids=oct)
def umask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


def test_a_new_file_gets_0666_less_the_umask(tmp_path, umask):
    out = _io.write_json(tmp_path / "new.json", {"a": 1})
    assert _mode(out) == 0o666 & ~umask
    assert out.read_text() == '{\n  "a": 1\n}\n'


def test_a_replaced_file_keeps_its_permissions(tmp_path):
    out = tmp_path / "old.json"
    out.write_text("old")
    os.chmod(out, 0o640)
    _io.write_json(out, [1])
    assert _mode(out) == 0o640 and out.read_text() == "[\n  1\n]\n"
    assert [p.name for p in tmp_path.iterdir()] == ["old.json"]  # no temporary file left


def test_the_umask_is_read_from_proc_or_else_by_setting_it(umask, monkeypatch):
    assert _io._umask() == umask

    def no_proc(*a, **k):
        raise OSError("no /proc here")

    monkeypatch.setattr(_io, "open", no_proc, raising=False)
    assert _io._umask() == umask
    assert os.umask(umask) == umask  # and left as it was
