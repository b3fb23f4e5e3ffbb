"""Atomic output: a failure mid-write leaves the old file or the old set, never a mix."""

from __future__ import annotations

import json
import os
import stat

import pytest

from hcbf_qp.atomic import (
    OutputSet,
    atomic_path,
    check_writable_dir,
    check_writable_file,
    write_json,
    write_text,
)
from hcbf_qp.errors import InvalidInputError


def test_write_text_replaces_whole_file(tmp_path):
    p = tmp_path / "a.txt"
    write_text(p, "old")
    write_text(p, "new")
    assert p.read_text() == "new"
    assert sorted(os.listdir(tmp_path)) == ["a.txt"]  # no temporary left behind


def test_interrupt_keeps_old_content(tmp_path):
    p = tmp_path / "a.json"
    write_json(p, {"v": 1})
    with pytest.raises(KeyboardInterrupt), atomic_path(p) as tmp:
        tmp.write_text('{"v": 2, "half')
        raise KeyboardInterrupt
    assert json.loads(p.read_text()) == {"v": 1}
    assert sorted(os.listdir(tmp_path)) == ["a.json"]


def test_write_json_refuses_nan_before_touching_file(tmp_path):
    p = tmp_path / "m.json"
    write_json(p, {"ok": True})
    with pytest.raises(ValueError):
        write_json(p, {"x": float("nan")})
    assert json.loads(p.read_text()) == {"ok": True}


def test_atomic_path_keeps_suffix(tmp_path):
    with atomic_path(tmp_path / "fig.png") as tmp:
        assert tmp.suffix == ".png"
        tmp.write_bytes(b"x")
    assert (tmp_path / "fig.png").read_bytes() == b"x"


def test_output_set_all_or_nothing(tmp_path):
    d = tmp_path / "results"
    with OutputSet(d) as out:
        write_text(out.path("metrics.json"), "1")
        write_text(out.path("fig4.png"), "old figure")
    # a second run that fails midway: nothing of it appears, the first set stays whole
    with pytest.raises(RuntimeError), OutputSet(d, replaces=("fig4.png",)) as out:
        write_text(out.path("metrics.json"), "2")
        raise RuntimeError("interrupted")
    assert (d / "metrics.json").read_text() == "1"
    assert (d / "fig4.png").read_text() == "old figure"
    assert sorted(p.name for p in d.iterdir()) == ["fig4.png", "metrics.json"]
    # a run without figures removes the stale figure it replaces
    with OutputSet(d, replaces=("fig4.png",)) as out:
        write_text(out.path("metrics.json"), "3")
    assert sorted(p.name for p in d.iterdir()) == ["metrics.json"]
    assert (d / "metrics.json").read_text() == "3"


def test_output_set_rejects_escaping_names(tmp_path):
    out = OutputSet(tmp_path)
    with pytest.raises(InvalidInputError, match="relative path"):
        out.path("../x")
    out.discard()


def test_check_writable_dir_errors(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(InvalidInputError, match="it is a file"):
        check_writable_dir(f)
    with pytest.raises(InvalidInputError, match="is a file, not a folder"):
        check_writable_dir(f / "sub")
    with pytest.raises(InvalidInputError, match="it is a folder"):
        check_writable_file(tmp_path)
    assert check_writable_dir(tmp_path / "new" / "deep").is_dir()
    # /proc refuses new entries even to root: an unwritable place on any Linux machine
    if os.path.isdir("/proc/self"):
        with pytest.raises(InvalidInputError, match="not writable"):
            check_writable_dir("/proc/hcbf-qp-test")


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_check_writable_dir_unwritable(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    with pytest.raises(InvalidInputError, match="not writable"):
        check_writable_dir(ro)
