"""Atomic npz writing: every member reads back exactly; deflate is spent only where it pays."""

from __future__ import annotations

import zipfile

import numpy as np

from quavmj.outputs.rundir.files import write_npz_atomic


def test_npz_members_read_back_exactly_and_only_compressible_ones_are_deflated(tmp_path):
    rng = np.random.default_rng(0)
    arrays = {
        "noise": rng.standard_normal((40_000, 4, 3)),  # 3.8 MB of float64 mantissas: stored
        "held": np.repeat(rng.standard_normal((40, 4, 3)), 1000, axis=0),  # piecewise constant: deflated
        "flags": rng.random((40_000, 4)) < 0.01,  # bool
        "small": np.array([1.0, np.nan, -np.inf]),
    }
    path = tmp_path / "t.npz"
    write_npz_atomic(path, arrays)
    with zipfile.ZipFile(path) as zf:
        kinds = {info.filename: info.compress_type for info in zf.infolist()}
    assert kinds == {
        "noise.npy": zipfile.ZIP_STORED,
        "held.npy": zipfile.ZIP_DEFLATED,
        "flags.npy": zipfile.ZIP_DEFLATED,
        "small.npy": zipfile.ZIP_DEFLATED,
    }
    with np.load(path) as npz:
        assert sorted(npz.files) == sorted(arrays)
        for name, value in arrays.items():
            assert npz[name].dtype == value.dtype and npz[name].shape == value.shape
            np.testing.assert_array_equal(npz[name], value, err_msg=name)
    assert [p.name for p in tmp_path.iterdir()] == ["t.npz"]  # no temporary file left behind


def _fail_mid_write(monkeypatch):
    """Make the npz writer fail after the first member's header and a few bytes of data are out:
    the disk filling up half-way through a rewrite (ENOSPC, as a full disk raises it)."""
    import errno

    real = np.lib.format.write_array

    def half(fp, array, *args, **kwargs):
        if array.size > 2:
            fp.write(b"\x00" * 64)
            raise OSError(errno.ENOSPC, "No space left on device")
        real(fp, array, *args, **kwargs)

    monkeypatch.setattr(np.lib.format, "write_array", half)


def test_a_rewrite_that_fails_mid_write_leaves_the_previous_file_intact(tmp_path, monkeypatch):
    """The run's files are rewritten in place of older ones (``--force``): a rewrite that fails
    half-way must leave the previous file whole under its name, not truncated or gone."""
    import pytest

    from quavmj.outputs.rundir.files import OutputWriteError

    path = tmp_path / "t.npz"
    before = {"a": np.arange(2.0)}
    write_npz_atomic(path, before)
    _fail_mid_write(monkeypatch)
    with pytest.raises(OutputWriteError, match="No space left on device"):
        write_npz_atomic(path, {"a": np.arange(2.0), "b": np.arange(1000.0)})
    with np.load(path) as npz:
        assert sorted(npz.files) == ["a"]
        np.testing.assert_array_equal(npz["a"], before["a"])


def test_a_failed_write_leaves_no_temporary_file(tmp_path, monkeypatch):
    import pytest

    from quavmj.outputs.rundir.files import OutputWriteError

    _fail_mid_write(monkeypatch)
    with pytest.raises(OutputWriteError):
        write_npz_atomic(tmp_path / "t.npz", {"b": np.arange(1000.0)})
    assert list(tmp_path.iterdir()) == []
