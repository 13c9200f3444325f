"""``reefscout vocab build``: a Hamming k-medians vocabulary of the images' ORB descriptors,
checked against brute force (each descriptor's word is its nearest centre) and the k-majority
fixed point (each centre the bitwise majority of its members), then used by ``map segment``."""

from __future__ import annotations

import cv2
import numpy as np
from typer.testing import CliRunner

from reefscout.cli import app
from reefscout.errors import InputError
from reefscout.semantics.vocabulary import BinaryVocabulary, hamming, image_descriptors


def _textured(rng, n=3, size=(240, 320)):
    from scipy import ndimage

    out = []
    for _ in range(n):
        f = ndimage.gaussian_filter(rng.random((*size, 3)), (2, 2, 0))
        out.append(np.clip((f - f.min()) / (f.max() - f.min()), 0, 1).astype(np.float32))
    return out


def test_vocab_build_is_a_k_majority_fixed_point_and_maps_with_it(tmp_path, rng):
    (tmp_path / "imgs").mkdir()
    imgs = _textured(rng)
    for i, im in enumerate(imgs):
        cv2.imwrite(str(tmp_path / "imgs" / f"{i}.png"), (im[..., ::-1] * 255).astype(np.uint8))
    runner = CliRunner()
    res = runner.invoke(app, ["vocab", "build", str(tmp_path / "imgs"), "--words", "16",
                              "-o", str(tmp_path / "v.npz")])
    assert res.exit_code == 0, res.output
    v = BinaryVocabulary.load(tmp_path / "v.npz")
    assert v.size == 16 and (tmp_path / "v.json").exists()
    d = np.concatenate([image_descriptors(cv2.imread(str(tmp_path / "imgs" / f"{i}.png"))
                                          [..., ::-1]) for i in range(3)])
    words = v.quantise(d)
    dist = hamming(d, v.centres)  # (n, K) brute force
    np.testing.assert_array_equal(dist[np.arange(len(d)), words], dist.min(1))
    # run to convergence (the loop stops when no centre changes): the k-majority fixed point,
    # each centre the bitwise majority of the descriptors nearest to it
    from reefscout.semantics.vocabulary import build_vocabulary

    v2 = build_vocabulary(d, 16, np.random.default_rng(0), iters=500)
    w2 = v2.quantise(d)
    bits = np.unpackbits(d, axis=1)
    for k in np.unique(w2):
        maj = np.packbits((2 * bits[w2 == k].sum(0) > (w2 == k).sum()).astype(np.uint8))
        np.testing.assert_array_equal(maj, v2.centres[k])
    res = runner.invoke(app, ["map", "segment", str(tmp_path / "imgs" / "0.png"), "--vocab",
                              str(tmp_path / "v.npz"), "--width", "160", "--cell-m", "0.24",
                              "-o", str(tmp_path / "seg")])
    assert res.exit_code == 0, res.output


def test_vocab_build_refuses_too_few_descriptors(tmp_path):
    cv2.imwrite(str(tmp_path / "flat.png"), np.full((64, 64, 3), 128, np.uint8))
    res = CliRunner().invoke(app, ["vocab", "build", str(tmp_path / "flat.png"), "-o",
                                   str(tmp_path / "v.npz")])
    assert isinstance(res.exception, InputError) and "descriptors" in str(res.exception)
    assert not (tmp_path / "v.npz").exists()


def test_a_corrupt_vocabulary_file_is_named(tmp_path):
    """A file that is not a zip (a truncated download) raised zipfile's BadZipFile."""
    import pytest

    from reefscout.errors import CorruptFileError
    from reefscout.semantics.vocabulary import load_vocabulary

    for name, data in (("junk.npz", b"PK\x03\x04junkjunk"), ("text.npz", b"not a zip at all")):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(CorruptFileError, match="is not a vocabulary file"):
            load_vocabulary(tmp_path / name)
    np.savez(tmp_path / "other.npz", a=np.ones(3))
    with pytest.raises(CorruptFileError, match="centres"):
        load_vocabulary(tmp_path / "other.npz")
