"""Keyed chunks: with ``JAXIM_CHUNK_KEY`` (or ``JAXIM_CHUNK_KEY_FILE``) set, every chunk carries
an HMAC over its arrays and record, and a chunk without one, under another key, or rewritten
with a recomputed checksum and possible numbers is refused; without a key the checksum proves
only that a chunk is unchanged since someone wrote it with jaxim's format."""

import os
import warnings

import numpy as np
import pytest

from jaxim import io, sweep
from jaxim.study import folder
from test_faults_links import repo_unchanged  # noqa: F401  (a fixture)
from test_faults import _chunks, _grid, _rewrite, _same, reference  # noqa: F401

pytestmark = pytest.mark.usefixtures("repo_unchanged")


def _possible(path):
    """A forgery the plausibility checks cannot see: run 0's episode returns shifted by a
    reward the world allows, the record and checksum recomputed."""
    def change(a, m):
        a["returns"] = a["returns"].copy()
        a["returns"][0] = np.where(a["returns"][0] < 0, a["returns"][0] + 1, a["returns"][0])
    _rewrite(path, change)


@pytest.fixture
def keyed(monkeypatch):
    monkeypatch.setenv(sweep.CHUNK_KEY_ENV, "secret one")
    monkeypatch.delenv(sweep.CHUNK_KEY_FILE_ENV, raising=False)


def _strictly(cache, reference):
    with warnings.catch_warnings():
        warnings.simplefilter("error", sweep.ChunkRejected)
        _same(_grid(cache), reference)


def test_keyed_chunks_are_reused_under_their_key(tmp_path, keyed, reference):  # noqa: F811
    cache = str(tmp_path / "c")
    _same(_grid(cache), reference)  # the key changes no number
    for f in _chunks(cache):
        assert len(io.read_arrays(f)[1]["hmac"]) == 64
        assert folder.is_jaxim_chunk(f)
    _strictly(cache, reference)


@pytest.mark.parametrize("how, needle", [
    ("unkeyed", "carries no HMAC"),
    ("other key", "its HMAC does not match the chunk key"),
    ("forged", "its HMAC does not match the chunk key"),
])
def test_a_chunk_not_keyed_by_this_key_is_refused(how, needle, tmp_path, monkeypatch,
                                                  reference):  # noqa: F811
    cache = str(tmp_path / "c")
    monkeypatch.delenv(sweep.CHUNK_KEY_FILE_ENV, raising=False)
    if how == "unkeyed":
        monkeypatch.delenv(sweep.CHUNK_KEY_ENV, raising=False)
    else:
        monkeypatch.setenv(sweep.CHUNK_KEY_ENV, "secret one" if how == "forged" else "other")
    _grid(cache)
    if how == "forged":
        _possible(_chunks(cache)[0])
    monkeypatch.setenv(sweep.CHUNK_KEY_ENV, "secret one")
    with pytest.warns(sweep.ChunkRejected, match=needle):
        _same(_grid(cache), reference)
    assert not folder.is_jaxim_chunk(_chunks(cache)[0] + ".rejected")


def test_without_a_key_a_possible_forgery_is_used(tmp_path, monkeypatch, reference):  # noqa: F811
    """What the plain checksum does not prove, shown: who wrote the chunk."""
    monkeypatch.delenv(sweep.CHUNK_KEY_ENV, raising=False)
    monkeypatch.delenv(sweep.CHUNK_KEY_FILE_ENV, raising=False)
    cache = str(tmp_path / "c")
    _grid(cache)
    _possible(_chunks(cache)[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error", sweep.ChunkRejected)
        forged = _grid(cache)
    assert not np.array_equal(forged.returns, reference.returns)


def test_a_key_file_works_and_a_bad_one_stops_before_any_work(tmp_path, monkeypatch, reference):  # noqa: F811
    monkeypatch.delenv(sweep.CHUNK_KEY_ENV, raising=False)
    keyfile = tmp_path / "key"
    keyfile.write_text("secret one\n")
    monkeypatch.setenv(sweep.CHUNK_KEY_FILE_ENV, str(keyfile))
    cache = str(tmp_path / "c")
    _grid(cache)
    monkeypatch.setenv(sweep.CHUNK_KEY_ENV, "secret one")  # the same key, given directly
    _strictly(cache, reference)
    monkeypatch.delenv(sweep.CHUNK_KEY_ENV)
    keyfile.write_text("  \n")
    with pytest.raises(io.FileCheckError, match="empty key file"):
        _grid(cache)
    os.remove(keyfile)
    with pytest.raises(io.FileCheckError, match="cannot be read"):
        _grid(cache)
