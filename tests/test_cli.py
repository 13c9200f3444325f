"""The `reefscout` command end to end on a small world."""

import json
import re
import subprocess
import sys

import numpy as np
from typer.testing import CliRunner

from reefscout.checkpoint import JobStore, source_fingerprint
from reefscout.cli import app
from reefscout.errors import InputError
from reefscout.io import FrameFolder
from reefscout.world import load_world

runner = CliRunner()


def test_generate_render_and_read_back(tmp_path):
    res = runner.invoke(app, ["world", "generate", "--preset", "small", "--seed", "3",
                              "--out", str(tmp_path / "w")])
    assert res.exit_code == 0, res.output
    w = load_world(tmp_path / "w")
    assert w.seed == 3 and w.config.name == "small"
    for png in ("classes", "targets", "bathymetry", "target_prob"):
        assert (tmp_path / "w" / "previews" / f"{png}.png").stat().st_size > 1000
    meta = json.loads((tmp_path / "w" / "meta.json").read_text())
    assert meta["seed"] == 3 and meta["reefscout_version"] and meta["parameters"]["preset"]
    assert meta["source_sha256"] == source_fingerprint()  # the code, with or without git

    res = runner.invoke(app, ["world", "render", str(tmp_path / "w"), "--frames", "5",
                              "--width", "160", "--height", "120", "--water", "hard",
                              "--out", str(tmp_path / "f")])
    assert res.exit_code == 0, res.output
    folder = FrameFolder(tmp_path / "f")
    assert len(folder) == 5 and folder[0].image.shape == (120, 160, 3)
    assert folder.meta["water"]["name"] == "hard"
    assert (tmp_path / "f" / "preview.png").exists()
    assert (tmp_path / "f" / "trajectory.csv").exists()
    ts = [f.timestamp_s for f in folder]
    assert np.all(np.diff(ts) > 0)


def test_from_labels(tmp_path):
    import cv2

    lab = np.zeros((80, 100, 3), np.uint8)
    lab[20:60, 30:70] = (240, 110, 170)
    cv2.imwrite(str(tmp_path / "l.png"), lab)
    res = runner.invoke(app, ["world", "from-labels", str(tmp_path / "l.png"), "--pixel-m",
                              "0.1", "--concentrations", "0.0,0.5", "--out", str(tmp_path / "w")])
    assert res.exit_code == 0, res.output
    w = load_world(tmp_path / "w")
    assert w.grid.shape == (16, 20)
    assert w.fractions[..., 1].mean() == np.float32(40 * 40 / (80 * 100))
    assert "enters at most" not in res.output
    # the same labels at 1 m a pixel: 160 x 200 cells of 0.5 m, of which a 1500 s mission
    # at 0.5 m/s enters at most 1500 (4.7 %): said, not refused
    res = runner.invoke(app, ["world", "from-labels", str(tmp_path / "l.png"), "--pixel-m",
                              "1", "--out", str(tmp_path / "big")])
    assert res.exit_code == 0, res.output
    assert load_world(tmp_path / "big").grid.shape == (160, 200)
    assert "enters at most 1500 of these 32000 cells (4.7 %)" in " ".join(res.output.split())


def test_bad_input_gives_a_message_and_exit_code_2(tmp_path):
    """The entry point turns an InputError into one line and exit code 2 (checked through a
    real process once); every other bad input here must raise an InputError that says what
    is wrong, before any work (checked in-process: a process per case costs ~2.5 s)."""
    cmd = [sys.executable, "-m", "reefscout.cli"]
    p = subprocess.run([*cmd, "world", "render", str(tmp_path / "missing"), "--out",
                        str(tmp_path / "o")], capture_output=True, text=True)
    assert p.returncode == 2
    assert "does not exist" in p.stderr and "Traceback" not in p.stderr
    p = subprocess.run([sys.executable, "-m", "reefscout", "info"], capture_output=True,
                       text=True)  # python -m reefscout works too
    assert p.returncode == 0 and "reefscout" in p.stdout

    def error(*args) -> str:
        res = runner.invoke(app, list(args))
        assert isinstance(res.exception, InputError), (args, res.output, res.exception)
        return str(res.exception)

    assert "unknown world preset" in error("world", "generate", "--preset", "atlantis",
                                           "--out", str(tmp_path / "o"))
    for prior, msg in (("0,1", "expected two finite numbers > 0"), ("1", "not recognised")):
        assert msg in error("mission", "run", "--world", "small", "--prior", prior, "--out",
                            str(tmp_path / "m"))
    assert "image footprint" in error("mission", "reproduce", "tables", "--image-targets", "3",
                                      "--out", str(tmp_path / "r"))
    assert "answer likelihood 'poisson'" in error("mission", "reproduce", "labels",
                                                  "--answer-likelihood", "poisson", "--out",
                                                  str(tmp_path / "l"))
    # a checkpoint of other code: a message naming the way out; --fresh starts again
    JobStore(tmp_path / "t" / "tables" / "jobs.sqlite", fingerprint="2" * 64).close()
    tables = ["mission", "reproduce", "tables", "--worlds", "small", "--predictors",
              "oracle", "--kinds", "search", "--selectors", "recent", "--bandwidths-kbps", "13.2",
              "--no-every", "--missions", "2", "--out", str(tmp_path / "t")]
    msg = error(*tables)
    assert "other reefscout code" in msg and "--fresh" in msg
    res = runner.invoke(app, [*tables, "--fresh"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "t" / "tables" / "results.csv").exists()


def test_color_commands(tmp_path, rng):
    import cv2

    from reefscout.color.scenes import make_scene
    from reefscout.io import save_range
    from reefscout.world.fields import smooth_colour_image

    sc = make_scene(smooth_colour_image((90, 120), rng), "hard", rng)
    cv2.imwrite(str(tmp_path / "i.png"), (sc.image[..., ::-1] * 255).round().astype(np.uint8))
    save_range(tmp_path / "r.tif", sc.range_m[1:, 1:])  # one pixel smaller, as real data
    res = runner.invoke(app, ["color", "correct", str(tmp_path / "i.png"),
                              str(tmp_path / "r.tif"), "-o", str(tmp_path / "o.png")])
    assert res.exit_code != 0 and "resample" in str(res.exception)
    for bad, why in ((["-o", str(tmp_path / "noext")], "image file ending in"),
                     (["-o", str(tmp_path / "o.png"), "--iters", "0"], "--iters")):
        res = runner.invoke(app, ["color", "correct", str(tmp_path / "i.png"),
                                  str(tmp_path / "r.tif"), "--resample", *bad])
        assert res.exit_code != 0 and why in str(res.exception)  # refused before the fit
        assert not (tmp_path / "noext").exists()
    res = runner.invoke(app, ["color", "correct", str(tmp_path / "i.png"),
                              str(tmp_path / "r.tif"), "-o", str(tmp_path / "out"), "--resample",
                              "--iters", "50", "--save-intermediates"])
    assert res.exit_code == 0, res.output
    for f in ("corrected.png", "direct.png", "backscatter.png", "attenuation_gain.png",
              "parameters.json"):
        assert (tmp_path / "out" / f).exists()
    (tmp_path / "imgs").mkdir()
    (tmp_path / "rngs").mkdir()
    for k in range(3):
        cv2.imwrite(str(tmp_path / "imgs" / f"{k}.png"), (sc.image * 255).astype(np.uint8))
        save_range(tmp_path / "rngs" / f"{k}.tif", sc.range_m)
    res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "--ranges",
                              str(tmp_path / "rngs"), "-o", str(tmp_path / "s"),
                              "--first-iters", "20", "--iters", "2"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (tmp_path / "s").glob("*.png")) == ["0.png", "1.png", "2.png"]
    # --pooled: one fit on a sample of the whole sequence (as StreamCalibration makes it),
    # then every frame corrected by it
    res = runner.invoke(app, ["color", "stream", str(tmp_path / "imgs"), "--ranges",
                              str(tmp_path / "rngs"), "-o", str(tmp_path / "pooled"),
                              "--first-iters", "20", "--pooled"])
    assert res.exit_code == 0, res.output
    from reefscout.color import DeepSeeColor, StreamCalibration
    from reefscout.io import load_frame

    cal = StreamCalibration(first_frames=3, iters=20, growth=None, start=DeepSeeColor())
    for k in range(3):
        f = load_frame(tmp_path / "imgs" / f"{k}.png", tmp_path / "rngs" / f"{k}.tif")
        assert cal.add(f.image, f.range_m, f.valid) == (k == 2)
    got = DeepSeeColor.from_json(tmp_path / "pooled" / "parameters.json").water()
    assert got == cal.model.water()


def test_color_correct_in_a_fresh_process_needs_no_numba(tmp_path, rng):
    """One frame is corrected by the torch model at every pixel, not by the numba tables,
    whose one-time load (~0.5 s) would cost more than the frame (issue #29's wall time): in a
    fresh process the command writes the same image as the tabulated library call (up to
    8-bit rounding) without importing numba, and exits normally (its output complete)."""
    import cv2

    from reefscout.color import DeepSeeColor
    from reefscout.color.scenes import make_scene
    from reefscout.io import load_frame, load_image, save_range
    from reefscout.world.fields import smooth_colour_image

    sc = make_scene(smooth_colour_image((90, 120), rng), "hard", rng)
    cv2.imwrite(str(tmp_path / "i.png"), (sc.image[..., ::-1] * 255).round().astype(np.uint8))
    save_range(tmp_path / "r.tif", sc.range_m)
    argv = ["reefscout", "color", "correct", str(tmp_path / "i.png"), str(tmp_path / "r.tif"),
            "-o", str(tmp_path / "o.png"), "--iters", "30"]
    code = ("import atexit, sys\n"
            "atexit.register(lambda: print('numba loaded:', 'numba' in sys.modules))\n"
            f"sys.argv = {argv!r}\n"
            "from reefscout.cli import main\n"
            "main()\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().endswith("numba loaded: False"), p.stdout
    f = load_frame(tmp_path / "i.png", tmp_path / "r.tif")
    dsc = DeepSeeColor(rng=np.random.default_rng(0), threads=1)  # the command's --seed 0
    dsc.fit(f.image, f.range_m, valid=f.valid, iters=30)
    want = np.round(dsc.correct(f.image, f.range_m, valid=f.valid).J * 255)
    got = np.round(load_image(tmp_path / "o.png") * 255)
    assert np.abs(got - want).max() <= 1


def test_progress_in_a_log_file_is_lines_with_counts_and_time_left(monkeypatch):
    """Where stderr is no terminal (nohup, a log file) rich draws only the final bar; the
    commands' progress then also prints lines, at most one per interval, and a count
    ``done/total`` in an experiment's message drives the bar."""
    import io

    from rich.console import Console

    from reefscout.cli import _common

    for interval, lines in ((0.0, 5), (3600.0, 1)):
        log = Console(file=io.StringIO(), force_terminal=False, width=200)
        monkeypatch.setattr(_common, "console", log)
        monkeypatch.setattr(_common, "PLAIN_PROGRESS_S", interval)
        with _common.reporting("missions") as say:
            for done in range(5):
                say(f"missions: {done}/4 chunks")
        out = log.file.getvalue().splitlines()
        said = [ln for ln in out if "elapsed" in ln]
        assert len(said) == lines, out
        assert re.match(r"missions: 0/4 chunks \(elapsed \d+:\d\d:\d\d", said[0]), said
        assert "4/4" in out[-1]  # rich's final state of the bar
    log = Console(file=io.StringIO(), force_terminal=False, width=200)
    monkeypatch.setattr(_common, "console", log)
    with _common.progress_bar(0.0) as prog:  # a bar without a count in its text gets one
        prog.advance(prog.add_task("frames", total=3))
    assert re.match(r"frames 1/3 \(elapsed \d+:\d\d:\d\d", log.file.getvalue())
    shown = Console(file=io.StringIO(), force_terminal=True, width=200)
    monkeypatch.setattr(_common, "console", shown)
    with _common.reporting("x") as say:
        say("x: 1/2")
    assert "elapsed" not in shown.file.getvalue()  # a terminal gets the live bar only
