"""The command line never surprises (issue #29): file problems are one-line errors, images
pair with range maps by name, everything is refused before the work starts, a failed run
leaves no output, implausible ranges are flagged and z-depth is converted."""

import subprocess
import sys

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from reefscout.camera import CameraIntrinsics
from reefscout.cli import app
from reefscout.cli._common import written_atomically
from reefscout.errors import InputError
from reefscout.io import save_range
from reefscout.io.pairing import pair_by_name

runner = CliRunner()


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "reefscout", *args], capture_output=True,
                          text=True, timeout=120)


def test_version_and_file_errors_without_tracebacks(tmp_path):
    """``--version`` and one file error through a real process (the entry point turns an
    InputError into one ``error:`` line and exit code 2); the other file errors in-process,
    where they must be InputErrors that name the problem."""
    from reefscout import __version__

    p = _cli("--version")
    assert p.returncode == 0 and p.stdout.strip() == f"reefscout {__version__}"
    p = _cli("color", "stream", str(tmp_path / "nowhere"), "-o", str(tmp_path / "o"))
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr and "does not exist" in p.stderr and "error:" in p.stderr
    (tmp_path / "a_file").write_text("x")
    for args, why in ((["color", "stream", str(tmp_path), "--ranges", str(tmp_path / "a_file"),
                        "-o", str(tmp_path / "o")], "is a file"),
                      (["color", "correct", str(tmp_path / "no.png"), str(tmp_path / "no.tif"),
                        "-o", str(tmp_path / "o.png")], "no.png")):
        res = runner.invoke(app, args)
        assert isinstance(res.exception, InputError), (args, res.output, res.exception)
        assert why in str(res.exception)
    assert not (tmp_path / "o").exists() and not (tmp_path / "o.png").exists()


def test_pairing_is_by_name_not_by_order(tmp_path):
    imgs = [tmp_path / n for n in ("3047.png", "3374.png", "0001.png")]
    rngs = [tmp_path / n for n in ("depth_3374.tif", "3047_range.tif", "0001.npy")]
    pairs = pair_by_name(imgs, rngs)
    assert [(a.name, b.name) for a, b in pairs] == [
        ("0001.png", "0001.npy"), ("3047.png", "3047_range.tif"), ("3374.png", "depth_3374.tif")]
    with pytest.raises(InputError, match=r"1 images have no range map .*3374\.png"):
        pair_by_name(imgs, rngs[1:])
    with pytest.raises(InputError, match="both match"):
        pair_by_name(imgs, [*rngs, tmp_path / "range_0001.tif"])
    with pytest.raises(InputError, match=r"have no image \(mask\.png\)\. Name each label "
                       r"mask after its image: 3047\.png with .*3047_label\.png"):
        pair_by_name(imgs[:1], [tmp_path / "3047_label.png", tmp_path / "mask.png"],
                     what="label mask")


def test_fuse_maps_checks_its_options_and_files_before_reading_a_map(tmp_path):
    """Every option of ``fuse maps`` is refused, naming it, before any model is read (the
    models given here do not exist, so reading one first would say that instead); a file that
    is not a saved model is named as such."""
    model = str(tmp_path / "r1_model.npz")
    for args, why in ((["--threshold", "abc"], "threshold 'abc'"),
                      (["--threshold", "1.5"], "threshold '1.5'"),
                      (["--method", "hungarian-l3"], "method 'hungarian-l3'"),
                      (["--similarity", "dot"], "similarity 'dot'"),
                      (["--ordinal-sigma", "-1"], "ordinal sigma -1.0")):
        res = runner.invoke(app, ["fuse", "maps", model, *args, "-o", str(tmp_path / "f")])
        assert isinstance(res.exception, InputError), (args, res.output, res.exception)
        assert why in str(res.exception)
    res = runner.invoke(app, ["fuse", "maps", str(tmp_path / "photo.png"), "-o",
                              str(tmp_path / "f")])
    assert isinstance(res.exception, InputError) and "map build" in str(res.exception)
    assert not (tmp_path / "f").exists()
    # a saved model named bare, with .npz, or with a dot of its own in the name
    from reefscout.camera import CameraIntrinsics, Pose
    from reefscout.frame import Frame
    from reefscout.grid import GridSpec
    from reefscout.semantics import TopicModel

    K = CameraIntrinsics.from_fov(64, 48, 60)
    img = np.random.default_rng(0).random((48, 64, 3)).astype(np.float32)
    m = TopicModel(GridSpec((20, 20), 0.1, (-1.0, -1.0)), rng=np.random.default_rng(0))
    m.observe(Frame(img, K.z_to_range(np.full((48, 64), 1.0, np.float32)),
                    np.ones((48, 64), bool), Pose.look_down(0.0, 0.0, 0.0), K, 0.0))
    m.refine(max_sweeps=2)
    for name in ("r1", "robot.2"):
        m.save(tmp_path / name)
    res = runner.invoke(app, ["fuse", "maps", str(tmp_path / "r1"),
                              str(tmp_path / "robot.2.npz"), "-o", str(tmp_path / "f")])
    assert res.exit_code == 0, (res.output, res.exception)
    assert (tmp_path / "f" / "fused.npz").exists()


def test_written_atomically_leaves_nothing_on_failure(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(RuntimeError), written_atomically(out, folder=True) as tmp:
        (tmp / "half.png").write_bytes(b"x")
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    with written_atomically(tmp_path / "f.png") as tmp:
        assert tmp.suffix == ".png"
        tmp.write_bytes(b"done")
    assert (tmp_path / "f.png").read_bytes() == b"done" and len(list(tmp_path.iterdir())) == 1


def _scene(tmp_path, rng, n=2, *, ranges=None):
    from reefscout.color.scenes import make_scene
    from reefscout.world.fields import smooth_colour_image

    sc = make_scene(smooth_colour_image((48, 64), rng), "hard", rng)
    (tmp_path / "imgs").mkdir()
    (tmp_path / "rngs").mkdir()
    for k in range(n):
        cv2.imwrite(str(tmp_path / "imgs" / f"{k}.png"), (sc.image * 255).astype(np.uint8))
        save_range(tmp_path / "rngs" / f"depth_{k}.tif",
                   sc.range_m if ranges is None else ranges(k, sc.range_m))
    return sc


def test_stream_refuses_a_bad_range_map_before_any_frame_and_writes_nothing(tmp_path, rng):
    _scene(tmp_path, rng, 3, ranges=lambda k, r: np.full_like(r, np.nan) if k == 2 else r)
    res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "--ranges",
                              str(tmp_path / "rngs"), "-o", str(tmp_path / "s"),
                              "--first-iters", "2000"])
    assert res.exit_code != 0 and "depth_2.tif has no valid pixel" in str(res.exception)
    assert "correcting" not in res.output  # refused in the check, before the slow first fit
    assert not (tmp_path / "s").exists()
    res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "--ranges",
                              str(tmp_path / "rngs"), "-o", str(tmp_path / "s"), "--iters", "-5"])
    assert res.exit_code != 0 and "--iters" in str(res.exception)
    assert not (tmp_path / "s").exists()


def test_millimetres_given_as_metres_are_flagged(tmp_path, rng):
    """The command says it once per file as it loads it (and the library's own warning is not
    repeated after it); the library warns a caller of ``fit`` itself, once per fit."""
    import warnings

    from reefscout.color import DeepSeeColor
    from reefscout.errors import ImplausibleRangeWarning

    _scene(tmp_path, rng, 1, ranges=lambda k, r: r * 1000)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "--ranges",
                                  str(tmp_path / "rngs"), "-o", str(tmp_path / "s"),
                                  "--first-iters", "5"])
    assert res.exit_code == 0, res.output
    assert res.output.replace("\n", " ").count("millimetres read as metres") == 1
    assert not [w for w in caught if issubclass(w.category, ImplausibleRangeWarning)]
    img = rng.random((24, 32, 3)).astype(np.float32)
    good, mm = np.full((24, 32), 3.0, np.float32), np.full((24, 32), 3000.0, np.float32)
    with pytest.warns(ImplausibleRangeWarning, match="reaches 3000 m"):
        DeepSeeColor().fit(img, mm, iters=1)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        DeepSeeColor().fit([img] * 3, [good, mm, mm], iters=1)
        DeepSeeColor().fit(img, good, iters=1)  # a plausible map: nothing
    assert [str(w.message)[:50] for w in caught] == [
        "2 of the batch's 3 range maps look implausible; th"]
    assert (tmp_path / "s" / "0.png").exists() and (tmp_path / "s" / "parameters.json").exists()
    assert not list(tmp_path.glob(".s.partial*"))


def test_z_depth_becomes_range_along_each_ray():
    """Closed form: a flat floor at z = 2 m seen straight down has range 2 / cos(theta), theta
    the ray's angle to the optical axis."""
    cam = CameraIntrinsics.from_fov(9, 7, 70.0)
    r = cam.z_to_range(np.full((7, 9), 2.0))
    u = (np.arange(9) - cam.cx) / cam.fx
    v = (np.arange(7) - cam.cy) / cam.fy
    want = 2.0 * np.sqrt(1 + u[None] ** 2 + v[:, None] ** 2)
    np.testing.assert_allclose(r, want, rtol=1e-6)
    assert r[3, 4] == pytest.approx(2.0)


def test_stream_with_z_depth_matches_stream_with_the_converted_range(tmp_path, rng):
    sc = _scene(tmp_path, rng, 1)
    cam = CameraIntrinsics.from_fov(64, 48, 60.0)
    z = sc.range_m / np.maximum(cam.z_to_range(np.ones((48, 64))), 1e-9)  # range -> z
    save_range(tmp_path / "rngs" / "depth_0.tif", z)
    common = ["--first-iters", "10", "--ranges", str(tmp_path / "rngs")]
    res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "-o",
                              str(tmp_path / "z"), "--depth-kind", "z", *common])
    assert res.exit_code == 0, res.output
    save_range(tmp_path / "rngs" / "depth_0.tif", sc.range_m)
    res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "-o",
                              str(tmp_path / "r"), *common])
    assert res.exit_code == 0, res.output
    a = cv2.imread(str(tmp_path / "z" / "0.png")).astype(int)
    b = cv2.imread(str(tmp_path / "r" / "0.png")).astype(int)
    assert np.abs(a - b).max() <= 2  # float32 round trip of the conversion


def test_pixels_without_range_are_corrected_smoothly_and_marked(tmp_path, rng):
    """A hole in the range map: `color stream` and `color correct` correct it at the nearest
    valid range (no raw patch with a hard edge) and write where it was as NAME_invalid.png."""
    def hole(k, r):
        r = r.copy()
        r[10:20, 20:30] = 0.0
        return r

    _scene(tmp_path, rng, 1, ranges=hole)
    res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "--ranges",
                              str(tmp_path / "rngs"), "-o", str(tmp_path / "s"),
                              "--first-iters", "5"])
    assert res.exit_code == 0, res.output
    mask = cv2.imread(str(tmp_path / "s" / "0_invalid.png"), cv2.IMREAD_UNCHANGED)
    want = np.zeros((48, 64), np.uint8)
    want[10:20, 20:30] = 255
    np.testing.assert_array_equal(mask, want)
    assert "NAME_invalid.png" in res.output.replace("\n", " ")
    out = tmp_path / "c.png"
    res = runner.invoke(app, ["color", "correct", str(tmp_path / "imgs" / "0.png"),
                              str(tmp_path / "rngs" / "depth_0.tif"), "-o", str(out),
                              "--iters", "5"])
    assert res.exit_code == 0, res.output
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "c_invalid.png"),
                                             cv2.IMREAD_UNCHANGED), want)
    # inside the hole the corrected colours continue those around it: no jump at its edge
    J = cv2.imread(str(out)).astype(float)
    raw = cv2.imread(str(tmp_path / "imgs" / "0.png")).astype(float)
    edge = np.abs(J[9, 20:30] - J[10, 20:30]).mean()
    assert edge < 0.5 * np.abs(raw[10, 20:30] - J[9, 20:30]).mean()


def test_serve_refuses_a_bad_semantic_map_before_making_its_database(tmp_path):
    """`serve --semantic-map` with a missing or unreadable map: a clear error, and no
    database left behind (the map is read before the supervisor opens it)."""
    db = tmp_path / "sup.sqlite"
    for bad in (tmp_path / "missing", tmp_path / "empty"):
        if bad.name == "empty":
            (tmp_path / "empty.npz").write_bytes(b"")
        res = runner.invoke(app, ["serve", "--world", "booby", "--semantic-map", str(bad),
                                  "--db", str(db)])
        assert res.exit_code != 0 and isinstance(res.exception, InputError), res.output
        assert not db.exists()


def test_color_reproduce_refuses_an_unknown_experiment_before_any_work(tmp_path):
    """``color reproduce`` (dropped by a refactor, restored): an unknown name is refused with
    the list of experiments, and nothing is written."""
    res = runner.invoke(app, ["color", "reproduce", "tabel-4.1", "--out", str(tmp_path / "c")])
    assert res.exit_code != 0
    assert "timing" in str(res.exception) and "quality" in str(res.exception)
    assert not (tmp_path / "c").exists()


def test_site_depth_balances_with_the_fitted_attenuation_and_is_checked_before_the_fit(
        tmp_path, rng):
    """``--site-depth M``: negative, not finite or beside ``--grey-patch`` is refused before
    the fit (nothing written); a good one saves the gains ``set_ambient_depth`` gives for
    the fitted water, and ``color stream`` takes it too."""
    import json

    from reefscout.color import DeepSeeColor

    _scene(tmp_path, rng, 1)
    img, rng_map = str(tmp_path / "imgs" / "0.png"), str(tmp_path / "rngs" / "depth_0.tif")
    _refused_before_the_fit(tmp_path, img, rng_map, [
        (["--site-depth", "-2"], ">= 0"), (["--site-depth", "nan"], ">= 0"),
        (["--site-depth", "3", "--grey-patch", "4,4,8,8"], "give one")])
    res = runner.invoke(app, ["color", "correct", img, rng_map, "-o", str(tmp_path / "o"),
                              "--iters", "20", "--site-depth", "5", "--save-intermediates"])
    assert res.exit_code == 0, res.output
    assert "daylight through 5 m" in res.output
    saved = DeepSeeColor.from_json(tmp_path / "o" / "parameters.json")
    wb = saved.white_balance.copy()
    np.testing.assert_allclose(saved.set_ambient_depth(5.0), wb, rtol=1e-6)
    assert np.prod(wb) == pytest.approx(1.0) and not np.allclose(wb, 1.0)
    res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "--ranges",
                              str(tmp_path / "rngs"), "-o", str(tmp_path / "s"), "--first-iters",
                              "5", "--site-depth", "5"])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "s" / "parameters.json").read_text())["white_balance"] != [
        1.0, 1.0, 1.0]
    res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "--ranges",
                              str(tmp_path / "rngs"), "-o", str(tmp_path / "s2"),
                              "--site-depth", "-1"])
    assert isinstance(res.exception, InputError) and not (tmp_path / "s2").exists()
    saved.white_balance = np.array([1.2, 1.0, 0.8])  # a grey reference in the parameters
    saved.to_json(tmp_path / "grey.json")
    res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "--ranges",
                              str(tmp_path / "rngs"), "-o", str(tmp_path / "s3"),
                              "--params", str(tmp_path / "grey.json"), "--site-depth", "5"])
    assert isinstance(res.exception, InputError) and "give one" in str(res.exception)
    assert not (tmp_path / "s3").exists()
    _refused_before_the_fit(tmp_path, img, rng_map, [
        (["--params", str(tmp_path / "grey.json"), "--site-depth", "5"], "give one")])


def _refused_before_the_fit(tmp_path, img: str, rng_map: str, cases) -> None:
    """Each ``(options, message)`` makes ``color correct`` (asked for a slow fit) raise an
    InputError naming it before the fit starts, and write nothing."""
    for extra, what in cases:
        res = runner.invoke(app, ["color", "correct", img, rng_map, "-o", str(tmp_path / "x.png"),
                                  "--iters", "5000", *extra])
        assert isinstance(res.exception, InputError) and what in str(res.exception), extra
        assert "fitting" not in res.output
    assert not (tmp_path / "x.png").exists()


def test_color_correct_balances_on_a_grey_patch_and_refuses_a_bad_one_before_the_fit(
        tmp_path, rng):
    """``--grey-patch X,Y,W,H``: malformed or outside the image is refused before the (slow)
    fit and writes nothing; a good one balances the output, and its gains are saved with the
    parameters for later frames (``--params``)."""
    import json

    _scene(tmp_path, rng, 1)
    img, rng_map = str(tmp_path / "imgs" / "0.png"), str(tmp_path / "rngs" / "depth_0.tif")
    bad = (("1,2,3", "X,Y,W,H"), ("0,0,0,5", "W, H >= 1"), ("60,40,10,10", "leaves"))
    _refused_before_the_fit(tmp_path, img, rng_map,
                            [(["--grey-patch", patch], what) for patch, what in bad])
    res = runner.invoke(app, ["color", "correct", img, rng_map, "-o", str(tmp_path / "o"),
                              "--iters", "20", "--grey-patch", "4,4,8,8", "--save-intermediates"])
    assert res.exit_code == 0, res.output
    assert "balanced on the grey patch" in res.output
    wb = json.loads((tmp_path / "o" / "parameters.json").read_text())["white_balance"]
    assert len(wb) == 3 and wb != [1.0, 1.0, 1.0]
    res = runner.invoke(app, ["color", "correct", img, rng_map, "-o", str(tmp_path / "o2"),
                              "--iters", "2", "--params", str(tmp_path / "o" / "parameters.json"),
                              "--save-intermediates"])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "o2" / "parameters.json").read_text())["white_balance"] == wb
    # and a stream started from them keeps the dive's grey reference
    res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "--ranges",
                              str(tmp_path / "rngs"), "-o", str(tmp_path / "s"), "--first-iters",
                              "2", "--params", str(tmp_path / "o" / "parameters.json")])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "s" / "parameters.json").read_text())["white_balance"] == wb
    res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "--ranges",
                              str(tmp_path / "rngs"), "-o", str(tmp_path / "s2"), "--params",
                              str(tmp_path / "missing.json")])
    assert isinstance(res.exception, InputError) and "--params" in str(res.exception)
    assert not (tmp_path / "s2").exists()


def test_every_seed_option_refuses_a_negative_seed_before_any_work(tmp_path):
    """numpy refuses a negative seed deep inside ``default_rng``; every command's ``--seed``
    (and ``--world-seed``) is an integer >= 0 checked as the command line is parsed, and the
    library's world generator names it too."""
    import typer.main

    from reefscout.errors import ConfigError
    from reefscout.world import generate_world

    seeds = []

    def walk(cmd, path):
        if hasattr(cmd, "commands"):  # a group
            for name, sub in cmd.commands.items():
                walk(sub, [*path, name])
        else:
            seeds.extend((path, p) for p in cmd.params if p.name in ("seed", "world_seed"))

    walk(typer.main.get_command(app), [])
    assert len(seeds) >= 20, seeds  # every command that draws anything takes a seed
    for path, p in seeds:
        assert p.min == 0, (path, p.name)  # what typer checks as it parses
    res = runner.invoke(app, ["world", "generate", "--preset", "small", "--seed", "-1",
                              "--out", str(tmp_path / "w")])
    assert res.exit_code == 2 and "--seed" in res.output and not (tmp_path / "w").exists()
    with pytest.raises(ConfigError, match="seed=-1"):
        generate_world("small", -1)


def test_an_unusable_torch_device_is_refused_before_the_fit(tmp_path):
    from reefscout.color import DeepSeeColor
    from reefscout.errors import ConfigError

    with pytest.raises(ConfigError, match="'tpu' is not a torch device"):
        DeepSeeColor(device="tpu")
    with pytest.raises(ConfigError, match="expected 'cpu' or 'cuda'"):
        DeepSeeColor(device="meta")
    import torch

    if not torch.cuda.is_available():
        with pytest.raises(ConfigError, match="no CUDA device"):
            DeepSeeColor(device="cuda")
    res = runner.invoke(app, ["color", "correct", str(tmp_path / "no.png"),
                              str(tmp_path / "no.tif"), "-o", str(tmp_path / "o.png"),
                              "--device", "tpu"])
    assert isinstance(res.exception, ConfigError) and "tpu" in str(res.exception)


def test_options_found_by_a_fuzz_are_refused_before_any_work(tmp_path):
    """Values a fuzz of every option (-1, 0, NaN, 1e12, '', 'zzz') found to end in a
    traceback, to run anyway or to be read as the default: each is refused with an error that
    names the option, before any output is written."""
    from reefscout._validate import MAX_IMAGE_WIDTH as MAX_WIDTH
    from reefscout.cli._common import check_cluster
    from reefscout.errors import ConfigError
    from reefscout.experiments.fusion import fusion_settings
    from reefscout.field.foxglove_out import FoxgloveLog

    for address in ("", "zzz", "1,2,x", "tcp://host", "tcp://:8786", "host:0"):
        res = runner.invoke(app, ["olp", "reproduce", "table-5.11", "--cluster", address,
                                  "--out", str(tmp_path / "o")])
        assert res.exit_code == 2 and "Dask scheduler address" in res.output, (address,
                                                                                 res.output)
    for address in ("tcp://10.0.0.5:8786", "10.0.0.5:8786", "localhost:8786", None):
        assert check_cluster(address) == address
    for kw, match in (({"repeats": 0}, "repeats=0"), ({"frames": -1}, "frames=-1"),
                      ({"width": MAX_WIDTH + 1}, "expected 16 to"),
                      ({"width": 8}, "expected 16 to"), ({"k_max": 10**8}, "at most 1024")):
        with pytest.raises(ConfigError, match=match):
            fusion_settings(**kw)
    assert fusion_settings(quick=True) == (1, 25, 320, (1, 2), 8)
    res = runner.invoke(app, ["fuse", "reproduce", "--k-max", "99999999", "--out",
                              str(tmp_path / "f")])
    assert isinstance(res.exception, ConfigError) and not (tmp_path / "f").exists()
    res = runner.invoke(app, ["demo", "--duration-s", "nan", "--out", str(tmp_path / "d")])
    assert isinstance(res.exception, InputError) and "--duration-s" in str(res.exception)
    assert not (tmp_path / "d").exists()
    res = runner.invoke(app, ["mission", "run", "--world", "small", "--foxglove", "70000",
                              "--out", str(tmp_path / "m")])
    assert isinstance(res.exception, InputError) and "--foxglove" in str(res.exception)
    assert not (tmp_path / "m").exists()
    with pytest.raises(ConfigError, match="not a TCP port"):
        FoxgloveLog(None, port=-1)


def test_map_segment_leaves_no_folder_when_a_photo_fails(tmp_path, rng):
    ok = tmp_path / "ok.png"
    cv2.imwrite(str(ok), rng.integers(0, 255, (60, 80, 3), dtype=np.uint8))
    (tmp_path / "empty.png").write_bytes(b"")
    res = runner.invoke(app, ["map", "segment", str(ok), str(tmp_path / "empty.png"),
                              "--width", "80", "--no-lda", "-o", str(tmp_path / "seg")])
    assert isinstance(res.exception, InputError) and "empty.png" in str(res.exception)
    assert not (tmp_path / "seg").exists()
    assert not [p for p in tmp_path.iterdir() if "partial" in p.name]


def test_numbers_a_second_fuzz_found_unchecked(tmp_path, rng):
    """The commands that need inputs, fuzzed the same way: a NaN refinement budget never
    ended (``t >= nan`` is never true), torch crashed creating 10^8 threads, huge widths and
    altitudes ran out of memory or rendered nothing; each is now refused by name."""
    from reefscout.color import DeepSeeColor
    from reefscout.errors import ConfigError
    from reefscout.grid import GridSpec
    from reefscout.semantics import TopicModel

    model = TopicModel(GridSpec.from_extent(4.0, 4.0, 0.5))
    for bad in (float("nan"), -1.0):
        with pytest.raises(ConfigError, match="budget_s"):
            model.refine(bad)
    with pytest.raises(ConfigError, match="max_sweeps"):
        model.refine(max_sweeps=-1)
    with pytest.raises(ConfigError, match="cores"):
        DeepSeeColor(threads=10**8)
    ok = tmp_path / "ok.png"
    cv2.imwrite(str(ok), rng.integers(0, 255, (60, 80, 3), dtype=np.uint8))
    for args, match in ((["map", "segment", str(ok), "--width", "99999999"], "--width"),
                        (["vocab", "build", str(ok), "--per-image", "-1"], "--per-image"),
                        (["vocab", "build", str(ok), "--width", "8"], "--width"),
                        (["map", "build", "--frames", str(tmp_path), "--budget", "nan"],
                         "--budget"),
                        (["world", "render", str(tmp_path), "--altitude", "1e12"],
                         "--altitude")):
        res = runner.invoke(app, [*args, "-o", str(tmp_path / "out.npz")])
        assert isinstance(res.exception, InputError), (args, res.output)
        assert match in str(res.exception)
    res = runner.invoke(app, ["world", "render", str(tmp_path), "--width", "99999",
                              "-o", str(tmp_path / "out")])
    assert res.exit_code == 2 and "--width" in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.png"]


_HELP_SCRIPT = """
import re, sys
import typer.main
from typer.testing import CliRunner
from reefscout.cli import app

cut = []
def walk(cmd, path):
    if hasattr(cmd, "commands"):
        for name, sub in cmd.commands.items():
            walk(sub, [*path, name])
    res = CliRunner().invoke(app, [*path, "--help"], terminal_width=int(sys.argv[1]))
    assert res.exit_code == 0, (path, res.output)
    cut.extend((" ".join(path), m) for m in re.findall(r"--[a-z-]*\\u2026", res.output))
walk(typer.main.get_command(app), [])
print(len(cut), cut)
"""


@pytest.mark.parametrize("columns", [80, 110])
def test_help_at_80_columns_and_wider_cuts_no_option_name(columns):
    """Rich's panels give names, ``--no-`` forms, types and help a column each; at 80 columns
    they cut long names ("--save-intermed…").  Below 110 columns the help is click's plain
    layout, which wraps the help under whole names; from 110 the panels fit."""
    import os

    p = subprocess.run([sys.executable, "-c", _HELP_SCRIPT, str(columns)], capture_output=True,
                       text=True, timeout=300, env={**os.environ, "COLUMNS": str(columns)})
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("0 "), p.stdout


def test_serve_refuses_a_host_or_port_it_cannot_listen_on_before_making_its_database(tmp_path):
    """The web server found an unresolvable --host or a taken --port only when it started,
    after the database was made and the token printed."""
    import socket

    db = tmp_path / "sup.sqlite"
    res = runner.invoke(app, ["serve", "--host", "no-such-host.invalid", "--db", str(db)])
    assert isinstance(res.exception, InputError) and "does not resolve" in str(res.exception)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        res = runner.invoke(app, ["serve", "--port", str(port), "--db", str(db)])
    assert isinstance(res.exception, InputError) and f":{port}" in str(res.exception)
    assert not db.exists() and "token" not in res.output


def test_a_zero_count_is_refused_not_read_as_the_default(tmp_path):
    """``fleet reproduce --missions 0`` flew the default 100 missions per cell (``missions or
    100``), and ``map reproduce --sampler-seeds 0`` was refused only after its progress bar
    had started; both are now refused as the command line is parsed, before any folder."""
    for args in (["fleet", "reproduce", "--missions", "0"],
                 ["map", "reproduce", "--sampler-seeds", "0"]):
        res = runner.invoke(app, [*args, "--out", str(tmp_path / "o")])
        assert res.exit_code == 2 and args[2] in res.output, (args, res.output)
        assert not (tmp_path / "o").exists()


#: commands whose positional inputs the walk below cannot make cheaply (saved topic models,
#: bags, a semantic-map raster); their numeric options are covered by their own tests
_WALK_SKIPS = {"fuse maps", "survey info", "survey map", "world from-map", "info"}


def test_every_numeric_option_of_every_command_refuses_nan_negative_and_infinite(tmp_path):
    """A walk over every integer and float option of every command (with valid inputs for
    its arguments), given ``nan``, ``-1`` and ``inf``: each is refused, as a one-line error
    (a ReefscoutError or click's usage error), within 20 s, and leaves no output folder.
    (No option here has a meaning for a negative or infinite value: counts, sizes, seeds,
    times, rates, ports and lengths.)  New options are walked too."""
    import signal

    import tifffile
    import typer.main

    from reefscout.errors import ReefscoutError

    rng = np.random.default_rng(0)
    img = (rng.random((60, 80, 3)) * 255).astype(np.uint8)
    lab = np.zeros((60, 80, 3), np.uint8)
    lab[:, 40:] = (0, 0, 255)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    cv2.imwrite(str(tmp_path / "lab.png"), lab)
    tifffile.imwrite(tmp_path / "a_range.tif", np.full((60, 80), 2.0, np.float32))
    for sub in ("imgs", "rngs"):
        (tmp_path / sub).mkdir()
    for i in range(2):
        cv2.imwrite(str(tmp_path / "imgs" / f"{i}.png"), img)
        tifffile.imwrite(tmp_path / "rngs" / f"{i}.tif", np.full((60, 80), 2.0, np.float32))
    res = runner.invoke(app, ["world", "generate", "--preset", "small", "--seed", "1",
                              "--out", str(tmp_path / "w")])
    assert res.exit_code == 0, res.output
    inputs = {"world from-labels": [tmp_path / "lab.png"],
              "world from-mosaic": [tmp_path / "a.png", tmp_path / "lab.png"],
              "world render": [tmp_path / "w"],
              "color correct": [tmp_path / "a.png", tmp_path / "a_range.tif"],
              "color stream": [tmp_path / "imgs", "--ranges", tmp_path / "rngs"],
              "color reproduce": ["table-4.1"], "olp reproduce": ["table-5.11"],
              "map segment": [tmp_path / "a.png"], "mission reproduce": ["tables"],
              "vocab build": [tmp_path / "a.png"]}
    cases = []

    def walk(cmd, path):
        if hasattr(cmd, "commands"):
            for name, sub in cmd.commands.items():
                walk(sub, [*path, name])
        elif " ".join(path) not in _WALK_SKIPS:
            out = next((o for p in cmd.params if p.name == "out" for o in p.opts), None)
            cases.extend((path, out, p.opts[0]) for p in cmd.params
                         if type(p).__name__ == "TyperOption" and not p.is_flag
                         and str(p.bare_type()) in ("int", "float"))

    walk(typer.main.get_command(app), [])
    assert len(cases) >= 60, len(cases)

    def late(*_):
        raise TimeoutError

    old = signal.signal(signal.SIGALRM, late)
    bad = []
    try:
        for path, out_opt, opt in cases:
            for value in ("nan", "-1", "inf"):
                out = tmp_path / "out" / "-".join([*path, opt, value])
                args = [*path, *map(str, inputs.get(" ".join(path), [])), opt, value]
                args += [out_opt, str(out)] if out_opt else []
                signal.alarm(20)
                try:
                    res = runner.invoke(app, args)
                finally:
                    signal.alarm(0)
                e = res.exception
                if (res.exit_code == 0 or isinstance(e, TimeoutError)
                        or not (e is None or isinstance(e, (SystemExit, ReefscoutError)))
                        or out.exists()):
                    bad.append((" ".join(args[:len(path)]), opt, value, res.exit_code, repr(e)))
    finally:
        signal.signal(signal.SIGALRM, old)
    assert not bad, bad


def test_labels_smaller_than_one_cell_are_refused_with_the_pixel_size(tmp_path):
    """``world from-labels --pixel-m 1e-12`` made a 1 x 1-cell world of 0 targets (every
    class in one cell): a raster less than one cell across is refused, naming pixel_m; one
    exactly a cell across (5 px at 0.1 m, the 0.5 m cell) is still a world."""
    from reefscout.errors import ConfigError
    from reefscout.world import HabitatClass, world_from_labels

    classes = (HabitatClass("sand", 0, 6.0, 0, 0, "sand"),
               HabitatClass("reef", 0.4, 3.0, 0.5, 0.2, "reef"))
    lab = np.zeros((5, 5), np.int32)
    lab[:, 3:] = 1
    assert world_from_labels(lab, 0.1, classes, 0).grid.shape == (1, 1)
    with pytest.raises(ConfigError, match=r"pixel_m=0\.09.*less than one 0\.5 m cell"):
        world_from_labels(lab, 0.09, classes, 0)
    cv2.imwrite(str(tmp_path / "lab.png"), np.repeat(lab[..., None] * 255, 3, -1).astype(np.uint8))
    res = runner.invoke(app, ["world", "from-labels", str(tmp_path / "lab.png"), "--pixel-m",
                              "1e-12", "--out", str(tmp_path / "w")])
    assert isinstance(res.exception, ConfigError) and "pixel_m=1e-12" in str(res.exception)
    assert not (tmp_path / "w").exists()


def test_demo_refuses_an_unknown_world_before_its_progress_bar(tmp_path):
    res = runner.invoke(app, ["demo", "--world", "bobby", "-o", str(tmp_path / "d")])
    assert isinstance(res.exception, InputError) and "'bobby'" in str(res.exception)
    assert "booby" in str(res.exception) and "mission time" not in res.output
    assert not (tmp_path / "d").exists()


def test_demo_world_photo_without_the_mosaic_is_refused_before_its_progress_bar(tmp_path,
                                                                               monkeypatch):
    """Found by running the installed wheel outside the checkout: the missing ../shared/data
    was reported after the bar had been drawn at 0/1500."""
    from reefscout.errors import MissingFileError

    monkeypatch.setenv("REEFSCOUT_DATA", str(tmp_path / "no-such-folder"))
    res = runner.invoke(app, ["demo", "--world", "photo", "-o", str(tmp_path / "d")])
    assert isinstance(res.exception, MissingFileError)
    assert "REEFSCOUT_DATA" in str(res.exception) and "mission time" not in res.output
    assert not (tmp_path / "d").exists()


def test_library_entry_points_name_a_bad_seed_count_or_shape():
    """Found by calling the public functions with what a user might pass: an int seed where a
    Generator belongs (``'int' object has no attribute 'integers'`` deep in the start-cell
    draw), a NaN frame count (silently one frame), two labellings of different lengths
    (scikit-learn's ValueError); each is now an InputError naming the argument."""
    from reefscout.explore import MissionConfig
    from reefscout.explore.simulate import run_mission
    from reefscout.fleet import FleetConfig, run_fleet
    from reefscout.semantics.metrics import ami
    from reefscout.world import generate_world, survey_trajectory

    w = generate_world("small", 1)
    cfg = MissionConfig(duration_s=50.0)
    from reefscout.camera import Pose
    from reefscout.explore.pipeline import PerceptionPipeline
    from reefscout.world import Renderer

    for fn in (lambda: run_mission(w, cfg, 3), lambda: run_fleet(w, cfg, FleetConfig(2), 3),
               lambda: Renderer(w, "clear").render(Pose.look_down(1.0, 1.0, 2.0), 3),
               lambda: PerceptionPipeline(w, rng=3)):
        with pytest.raises(InputError, match=r"rng=3; expected a numpy\.random\.Generator"):
            fn()
    with pytest.raises(InputError, match="n_frames=nan"):
        survey_trajectory(w, float("nan"))
    assert len(survey_trajectory(w, 5.0)) == 5
    with pytest.raises(InputError, match=r"\(3,\) and labels \(4,\)"):
        ami(np.zeros(3), np.zeros(4))
    a = np.array([[0, 0, 1], [1, 2, 2]])
    assert ami(a, a + 5) == pytest.approx(1.0) == ami(a.ravel(), (a + 5).ravel())
    with pytest.raises(InputError, match="shape"):
        ami(a, a.reshape(3, 2))


def test_family_seeds_must_be_first_and_count(tmp_path, monkeypatch):
    """``--family-seeds 5`` was a ValueError from tuple unpacking, ``1.5,3`` silently flew
    seeds 1-3, and ``0,3`` (world seed 0) was refused as not positive."""
    import reefscout.experiments.labels as labels

    for bad in ("5", "1.5,3", "-1,3", "0,0", "a,b", "1,2,3"):
        res = runner.invoke(app, ["mission", "reproduce", "labels", "--family-seeds", bad,
                                  "--out", str(tmp_path / "l")])
        assert isinstance(res.exception, InputError), (bad, res.output, res.exception)
        assert "FIRST,COUNT" in str(res.exception) and not (tmp_path / "l").exists()
    seen = {}

    def fake(out, **kw):
        seen.update(kw)
        raise KeyboardInterrupt  # stop before any mission

    monkeypatch.setattr(labels, "run_labels", fake)
    runner.invoke(app, ["mission", "reproduce", "labels", "--family-seeds", "0,3", "--out",
                        str(tmp_path / "l")])
    assert tuple(seen["seeds"]) == (0, 1, 2)


def test_survey_on_a_reefscout_frame_folder_names_the_command_that_maps_it(tmp_path):
    """Found trying `survey info` on `world render`'s output, as a newcomer would: the
    reader asked for a camera calibration the folder already holds."""
    res = runner.invoke(app, ["world", "generate", "--preset", "small", "--seed", "1", "--out",
                              str(tmp_path / "w")])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["world", "render", str(tmp_path / "w"), "--frames", "2",
                              "--width", "64", "--height", "48", "-o", str(tmp_path / "f")])
    assert res.exit_code == 0, res.output
    for cmd in (["survey", "info", str(tmp_path / "f")],
                ["survey", "map", str(tmp_path / "f"), "-o", str(tmp_path / "m")]):
        res = runner.invoke(app, cmd)
        assert isinstance(res.exception, InputError), res.output
        assert "map build --frames" in str(res.exception)
    assert not (tmp_path / "m").exists()
