"""Loaders: every format round-trips; every malformed input raises InputError with a message."""

import cv2
import numpy as np
import pytest
import tifffile
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from reefscout.errors import (
    CorruptFileError,
    DTypeError,
    EmptyFileError,
    InputError,
    MissingFileError,
    ShapeError,
    UnsupportedFormatError,
    ValueRangeError,
)
from reefscout.frame import Frame, range_validity
from reefscout.io import (
    load_frame,
    load_image,
    load_range,
    resample_range,
    save_image,
    save_range,
    to_float_image,
)


@pytest.mark.parametrize("suffix", [".png", ".tif"])
@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_image_round_trip_exact(tmp_path, rng, suffix, bits, channels):
    dtype = np.uint8 if bits == 8 else np.uint16
    top = 255 if bits == 8 else 65535
    shape = (17, 23) if channels == 1 else (17, 23, channels)
    raw = rng.integers(0, top + 1, size=shape, dtype=dtype)
    p = tmp_path / f"im{suffix}"
    if suffix == ".png":
        bgr = raw if channels == 1 else (raw[..., ::-1] if channels == 3 else
                                        raw[..., [2, 1, 0, 3]])
        assert cv2.imwrite(str(p), np.ascontiguousarray(bgr))
    else:
        tifffile.imwrite(p, raw)
    img = load_image(p)
    assert img.dtype == np.float32 and img.shape == (17, 23, 3)
    expect = raw[..., :3] if channels > 1 else np.repeat(raw[..., None], 3, axis=2)
    np.testing.assert_array_equal(np.round(img * top).astype(dtype), expect)
    grey = load_image(p, rgb=False)
    assert grey.ndim == (2 if channels == 1 else 3)


def test_jpeg_and_save_image(tmp_path, rng):
    # channel order survives the JPEG round trip: a flat orange patch stays orange
    flat = np.zeros((32, 48, 3), np.float32) + np.array([0.9, 0.5, 0.1], np.float32)
    back = load_image(save_image(tmp_path / "a.jpg", flat))
    assert back.shape == flat.shape
    np.testing.assert_allclose(back.mean(axis=(0, 1)), [0.9, 0.5, 0.1], atol=0.03)
    img = rng.random((32, 48, 3)).astype(np.float32)
    p16 = save_image(tmp_path / "a.png", img, bits=16)
    np.testing.assert_allclose(load_image(p16), img, atol=0.5 / 65535 + 1e-7)
    with pytest.raises(UnsupportedFormatError):
        save_image(tmp_path / "a.jpg", img, bits=16)


def test_bad_image_files(tmp_path):
    with pytest.raises(MissingFileError, match="does not exist"):
        load_image(tmp_path / "nope.png")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(EmptyFileError, match="empty"):
        load_image(tmp_path / "empty.png")
    (tmp_path / "bad.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage garbage")
    with pytest.raises(CorruptFileError, match="could not be decoded"):
        load_image(tmp_path / "bad.png")
    (tmp_path / "bad.tif").write_bytes(b"II*\x00 this is not a tiff")
    with pytest.raises(CorruptFileError):
        load_image(tmp_path / "bad.tif")
    (tmp_path / "x.bmp").write_bytes(b"BM....")
    with pytest.raises(UnsupportedFormatError, match="expected one of"):
        load_image(tmp_path / "x.bmp")
    with pytest.raises(MissingFileError, match="directory"):
        load_image(tmp_path)
    # a truncated PNG: the header survives, the data does not
    ok = tmp_path / "ok.png"
    cv2.imwrite(str(ok), np.zeros((64, 64, 3), np.uint8) + 100)
    (tmp_path / "trunc.png").write_bytes(ok.read_bytes()[:40])
    with pytest.raises(CorruptFileError):
        load_image(tmp_path / "trunc.png")


def test_to_float_image_rejects_what_it_cannot_read():
    with pytest.raises(DTypeError, match="uint8, uint16 or float"):
        to_float_image(np.zeros((4, 4, 3), np.int32))
    with pytest.raises(DTypeError):
        to_float_image(np.zeros((4, 4), bool))
    with pytest.raises(ValueRangeError, match=r"\[0, 1\]"):
        to_float_image(np.full((4, 4, 3), 2.0))
    with pytest.raises(ValueRangeError, match="NaN"):
        to_float_image(np.full((4, 4, 3), np.nan))
    with pytest.raises(ShapeError, match="expected"):
        to_float_image(np.zeros((4, 4, 5), np.uint8))
    with pytest.raises(ShapeError):
        to_float_image(np.zeros((0, 4, 3), np.uint8))
    with pytest.raises(InputError):
        to_float_image([[1, 2], [3]])  # ragged


@settings(max_examples=200, suppress_health_check=[HealthCheck.too_slow])
@given(hnp.arrays(dtype=hnp.scalar_dtypes(),
                  shape=hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=6)))
def test_to_float_image_never_crashes_unhelpfully(arr):
    """Any array either converts to float32 in [0, 1] or raises an InputError."""
    try:
        out = to_float_image(arr)
    except InputError as exc:
        assert "expected" in str(exc)
    else:
        assert out.dtype == np.float32 and out.ndim == 3 and out.shape[2] == 3
        assert np.all((out >= 0) & (out <= 1))


@settings(max_examples=200)
@given(hnp.arrays(dtype=st.sampled_from([np.float32, np.float64, np.int32, np.uint16]),
                  shape=hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=8)))
def test_range_validity_invariants(arr):
    r, valid = range_validity(arr)
    assert r.dtype == np.float32 and valid.dtype == bool and r.shape == arr.shape
    assert np.all(np.isfinite(r))
    assert np.all(r[~valid] == 0) and np.all(r[valid] > 0)
    src = arr.astype(np.float64)
    np.testing.assert_array_equal(valid, np.isfinite(src) & (src > 0) & (r > 0))


def test_range_validity_masks_bad_values():
    arr = np.array([[1.5, np.nan, np.inf], [-np.inf, 0.0, -2.0]], np.float32)
    before = arr.copy()
    r, v = range_validity(arr)
    np.testing.assert_array_equal(v, [[True, False, False], [False, False, False]])
    np.testing.assert_array_equal(r, [[1.5, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(arr, before)  # input untouched
    with pytest.raises(ShapeError):
        range_validity(np.zeros((2, 2, 2)))
    with pytest.raises(DTypeError):
        range_validity(np.zeros((2, 2), complex))


@pytest.mark.parametrize("suffix", [".npy", ".tif", ".png"])
def test_range_round_trip(tmp_path, rng, suffix):
    r = (rng.random((9, 11)) * 10 + 0.2).astype(np.float32)
    r[0, 0] = np.nan
    r[1, 1] = 0
    r[2, 2] = -1
    p = save_range(tmp_path / f"r{suffix}", r)
    back, valid = load_range(p)
    expect_valid = np.isfinite(r) & (r > 0)
    np.testing.assert_array_equal(valid, expect_valid)
    tol = 0.0005 + 1e-6 if suffix == ".png" else 0  # PNG stores whole millimetres
    np.testing.assert_allclose(back[valid], r[expect_valid], atol=tol)


def test_bad_range_files(tmp_path):
    cv2.imwrite(str(tmp_path / "r8.png"), np.zeros((4, 4), np.uint8))
    with pytest.raises(DTypeError, match="16-bit PNG"):
        load_range(tmp_path / "r8.png")
    np.save(tmp_path / "rgb.npy", np.ones((4, 4, 3)))
    with pytest.raises(ShapeError, match="single-channel"):
        load_range(tmp_path / "rgb.npy")
    (tmp_path / "bad.npy").write_bytes(b"not numpy at all")
    with pytest.raises(CorruptFileError):
        load_range(tmp_path / "bad.npy")
    np.save(tmp_path / "s.npy", np.array(["a", "b"]))
    with pytest.raises(DTypeError):
        load_range(tmp_path / "s.npy")
    np.save(tmp_path / "empty.npy", np.zeros((0, 3)))
    with pytest.raises(ShapeError, match="empty"):
        load_range(tmp_path / "empty.npy")
    (tmp_path / "r.exr").write_bytes(b"x")
    with pytest.raises(UnsupportedFormatError, match="expected one of"):
        load_range(tmp_path / "r.exr")


def test_frame_size_mismatch_needs_explicit_resampling(tmp_path, rng):
    img = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    r = np.full((18, 28), 3.0, np.float32)
    r[0, 0] = np.nan
    with pytest.raises(ShapeError, match="resample='nearest'"):
        Frame.from_arrays(img, r)
    f = Frame.from_arrays(img, r, resample="nearest")
    assert f.range_m.shape == (20, 30) and not f.valid[0, 0] and f.valid.sum() >= 20 * 30 - 4
    cv2.imwrite(str(tmp_path / "i.png"), img)
    np.save(tmp_path / "r.npy", r)
    with pytest.raises(ShapeError):
        load_frame(tmp_path / "i.png", tmp_path / "r.npy")
    assert load_frame(tmp_path / "i.png", tmp_path / "r.npy", resample="nearest").shape == (20, 30)
    with pytest.raises(UnsupportedFormatError):
        resample_range(r, np.ones_like(r, bool), (20, 30), method="bilinear")


def test_frame_validates_its_arrays():
    img = np.zeros((4, 5, 3), np.float32)
    r, v = range_validity(np.ones((4, 5)))
    Frame(img, r, v)
    with pytest.raises(ShapeError):
        Frame(img, r[:, :4], v[:, :4])
    with pytest.raises(DTypeError):
        Frame(img.astype(np.float64), r, v)
    with pytest.raises(ValueRangeError):
        Frame(img + 2, r, v)
    for bad in (np.nan, np.inf, -np.inf, -1e-7):  # one pixel of one channel is enough
        one = img.copy()
        one[2, 3, 1] = bad
        with pytest.raises(ValueRangeError, match="outside"):
            Frame(one, r, v)
    with pytest.raises(ShapeError):
        Frame(np.zeros((4, 5), np.float32), r, v)
    for bad in (np.nan, np.inf, "noon"):  # a stamp that orders nothing
        with pytest.raises(ValueRangeError, match="timestamp_s"):
            Frame(img, r, v, timestamp_s=bad)
    assert Frame(img, r, v, timestamp_s=-2.5).timestamp_s == -2.5  # before the start: fine


def test_label_raster_merges_edge_colours(tmp_path):
    from reefscout.io import load_label_raster

    lab = np.zeros((200, 200, 3), np.uint8)
    lab[:, 100:] = (200, 30, 30)
    lab[10, 100] = (190, 35, 32)  # an anti-aliased edge pixel (1 in 40000)
    cv2.imwrite(str(tmp_path / "l.png"), lab[..., ::-1])
    r = load_label_raster(tmp_path / "l.png")
    assert r.n_classes == 2 and r.labels[10, 100] == 1 and r.labels[0, 0] == 0
    np.testing.assert_array_equal(r.colours, [[0, 0, 0], [200, 30, 30]])
    cv2.imwrite(str(tmp_path / "g.png"), np.array([[0, 3], [2, 1]], np.uint8))
    np.testing.assert_array_equal(load_label_raster(tmp_path / "g.png").labels,
                                  [[0, 3], [2, 1]])


def test_raw_files_are_decoded_or_refused_clearly(tmp_path):
    pytest.importorskip("rawpy", reason="rawpy (the [raw] extra) is not installed")
    (tmp_path / "x.dng").write_bytes(b"II*\x00" + b"\x00" * 64)
    with pytest.raises(CorruptFileError, match="raw camera file"):
        load_image(tmp_path / "x.dng")


@settings(max_examples=30, deadline=None)
@given(hnp.arrays(np.int32, st.integers(1, 500),
                  elements=st.one_of(st.integers(0, 20), st.integers(0, (1 << 24) - 1))))
def test_colour_counting_is_numpys_unique(code):
    """The label raster's colour table by counting equals ``np.unique``'s three arrays (the
    small range of values makes repeats common)."""
    from reefscout.io.labels import _count_colours

    want = np.unique(code, return_inverse=True, return_counts=True)
    got = _count_colours(code)
    for w, g in zip(want, got, strict=True):
        np.testing.assert_array_equal(g, w)
        assert g.dtype == w.dtype
