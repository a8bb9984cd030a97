"""Atomic npz writing: every member reads back exactly; deflate is spent only where it pays."""

from __future__ import annotations

import zipfile

import numpy as np

from quavmj.outputs.files import write_npz_atomic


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
