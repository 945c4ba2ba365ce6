"""fdi.files: writers of one file at once each rename a whole file; cache entries that cannot be read."""

import os
import threading

import pytest

from fdi.files import read_cache_entry, write_atomic


def test_two_writers_of_one_file_each_rename_a_whole_file_of_their_own(tmp_path, monkeypatch):
    """Writer a has its temporary file written when writer b writes and renames its own; then a
    renames: both succeed, the file is a's whole data, and no temporary file is left."""
    target, b_renamed, a_ready = tmp_path / "entry.pt", threading.Event(), threading.Event()
    replace, errors = os.replace, []

    def paused_replace(src, dst):
        if threading.current_thread().name == "a":
            a_ready.set()
            assert b_renamed.wait(10)
        replace(src, dst)

    def write(data):
        try:
            write_atomic(target, data)
        except Exception as err:
            errors.append(err)

    monkeypatch.setattr(os, "replace", paused_replace)
    a = threading.Thread(target=write, args=(b"a" * 100_000,), name="a")
    a.start()
    assert a_ready.wait(10)
    write(b"b" * 10)
    b_renamed.set()
    a.join(10)
    assert errors == [] and target.read_bytes() == b"a" * 100_000
    assert os.listdir(tmp_path) == ["entry.pt"]


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640), (0o002, 0o664)])
def test_a_written_file_has_the_mode_the_umask_gives(tmp_path, umask, mode):
    previous = os.umask(umask)
    try:
        path = write_atomic(tmp_path / "metrics.json", b"{}")
    finally:
        os.umask(previous)
    assert path.stat().st_mode & 0o777 == mode and path.read_bytes() == b"{}"


def test_a_missing_entry_is_none_without_a_warning_and_a_bad_one_warns_once(tmp_path, recwarn):
    assert read_cache_entry(tmp_path / "none.pt", lambda path: path.read_bytes()) is None
    assert len(recwarn) == 0
    (tmp_path / "bad.pt").write_text("x")

    def load(path):
        raise KeyError("hparams")

    with pytest.warns(RuntimeWarning) as caught:
        assert read_cache_entry(tmp_path / "bad.pt", load) is None
    assert [str(w.message) for w in caught] == [
        f"cache entry {tmp_path / 'bad.pt'} cannot be used, recomputing it: KeyError: 'hparams'"]
