"""Precomputed depth read by its metadata (``bevlab.data.depth_store``)."""

import json

import numpy as np
import pytest
import torch

from bevlab.data.depth_store import DepthStore


@pytest.mark.parametrize(
    "fmt,scale,tol",
    [("png_uint16", 256.0, 1 / 512), ("png_uint16", 200.0, 1 / 400), ("npy_float16", None, 0.02)],
)
def test_each_format_round_trips_depth_in_metres(tmp_path, fmt, scale, tol):
    store = DepthStore.create(tmp_path / "d", fmt, scale, model="test")
    depth = np.linspace(0.0, 80.0, 12 * 16, dtype=np.float32).reshape(12, 16)
    path = store.write("tok", depth)
    assert path.suffix == (".png" if fmt == "png_uint16" else ".npy")
    back = DepthStore(tmp_path / "d").read("tok")
    assert back.dtype == torch.float32 and back.shape == (12, 16)
    assert torch.allclose(
        back, torch.from_numpy(depth), atol=tol * 80 if fmt == "npy_float16" else tol
    )
    assert back[0, 0] == 0.0  # no depth stays no depth
    small = DepthStore(tmp_path / "d").read("tok", size=(8, 6))  # (W, H), nearest
    assert small.shape == (6, 8) and torch.isin(small, back).all()  # no interpolation


def test_the_scale_comes_from_the_metadata_not_from_the_file(tmp_path):
    s = DepthStore.create(tmp_path / "d", "png_uint16", 256.0)
    s.write("tok", np.full((4, 4), 10.0, dtype=np.float32))
    meta = tmp_path / "d" / "meta.json"
    meta.write_text(json.dumps({"format": "png_uint16", "scale": 200.0}))
    assert torch.allclose(DepthStore(tmp_path / "d").read("tok"), torch.tensor(12.8))


def test_bad_metadata_and_files_name_what_was_expected(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    with pytest.raises(FileNotFoundError, match=r"meta.json: missing.*png_uint16.*npy_float16"):
        DepthStore(d)
    (d / "meta.json").write_text(json.dumps({"scale": 256}))
    with pytest.raises(
        ValueError, match=r"'format' is None; expected one of \['png_uint16', 'npy_float16'\]"
    ):
        DepthStore(d)
    (d / "meta.json").write_text(json.dumps({"format": "png_uint16"}))
    with pytest.raises(ValueError, match="png_uint16 needs 'scale'"):
        DepthStore(d)
    (d / "meta.json").write_text(json.dumps({"format": "npy_float16"}))
    np.save(d / "tok.npy", np.zeros((4, 4), dtype=np.float32))
    with pytest.raises(ValueError, match=r"tok.npy: expected a 2-D float16 array.*float32"):
        DepthStore(d).read("tok")
    with pytest.raises(FileNotFoundError, match="other.npy: file is missing"):
        DepthStore(d).read("other")
