"""`reefscout color correct` on a 1.1 MP frame against the library call it wraps (issue #29:
wall time within 1.5x, on an idle machine and beside two CPU-bound processes).

The library side does what a user's code does: load the frame, fit 800 iterations (the
command's default) with one torch thread, correct (the default numba tables), save; once as
a user's script (a fresh interpreter) and once in this warm process (no imports, the kernels
already loaded: the comparison the target is about).  A fresh process pays ~0.8 s to import
torch; the command avoids the rest of a fresh process's costs: numba's one-time load (~0.5 s;
its single frame is corrected by the torch model instead, ``DeepSeeColor.correct(lut=False)``),
the interpreter's last garbage collection over torch's modules (~0.4 s; ``gc.freeze`` at
exit, ``reefscout.cli.main``) and torch's optimisers' import of torch._dynamo (~1.3-3 s;
DeepSeeColor has its own Adam, ``color/adam.py``).  It adds argument and range-map checks and
its messages.
"""

from __future__ import annotations

import multiprocessing as mp
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from rich.console import Console

from bench_foundation import report

ITERS = 800
SEED = 3


def _burn(stop) -> None:
    x = 0.0
    while not stop.is_set():
        for i in range(100_000):
            x += i * 1e-9


def _library(img: Path, rng_path: Path, out: Path) -> float:
    from reefscout.color import DeepSeeColor
    from reefscout.io import load_frame, save_image

    t0 = time.perf_counter()
    f = load_frame(img, rng_path)
    d = DeepSeeColor(rng=np.random.default_rng(0), threads=1)
    d.fit(f.image, f.range_m, valid=f.valid, iters=ITERS)
    save_image(out, d.correct(f.image, f.range_m, valid=f.valid).J)
    return time.perf_counter() - t0


_SCRIPT = """
import sys
import numpy as np
from reefscout.color import DeepSeeColor
from reefscout.io import load_frame, save_image
f = load_frame(sys.argv[1], sys.argv[2])
d = DeepSeeColor(rng=np.random.default_rng(0), threads=1)
d.fit(f.image, f.range_m, valid=f.valid, iters=int(sys.argv[4]))
save_image(sys.argv[3], d.correct(f.image, f.range_m, valid=f.valid).J)
"""


def _script(img: Path, rng_path: Path, out: Path) -> float:
    """The library call as a user's script runs it: a fresh interpreter, imports included."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", _SCRIPT, str(img), str(rng_path), str(out),
                    str(ITERS)], check=True, capture_output=True)
    return time.perf_counter() - t0


def _command(img: Path, rng_path: Path, out: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "reefscout", "color", "correct", str(img),
                    str(rng_path), "-o", str(out), "--iters", str(ITERS)], check=True,
                   capture_output=True)
    return time.perf_counter() - t0


def main() -> int:
    from reefscout.color.scenes import make_scene
    from reefscout.experiments.color import natural_J
    from reefscout.io import save_range

    console = Console()
    rng = np.random.default_rng(SEED)
    J, _ = natural_J((855, 1280), rng)  # 1.09 MP
    sc = make_scene(J, "hard", rng)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        img, rpath = tmp / "frame.png", tmp / "frame_range.tif"
        cv2.imwrite(str(img), (sc.image[..., ::-1] * 255).round().astype(np.uint8))
        save_range(rpath, sc.range_m)
        for load in ("idle", "beside 2 CPU-bound processes"):
            stop = mp.Event()
            procs = [mp.Process(target=_burn, args=(stop,)) for _ in range(2 if load != "idle"
                                                                              else 0)]
            for p in procs:
                p.start()
            try:
                lib = min(_library(img, rpath, tmp / "lib.png") for _ in range(2))
                scr = min(_script(img, rpath, tmp / "scr.png") for _ in range(2))
                cmd = min(_command(img, rpath, tmp / "cmd.png") for _ in range(2))
            finally:
                stop.set()
                for p in procs:
                    p.join()
            rows.append(dict(name=f"color correct 1.1 MP, {ITERS} iters, {load}", value=cmd,
                             unit="s", baseline=f"library script {scr:.2f} s (fresh process)",
                             ratio=f"{cmd / scr:.2f}x (target <= 1.5x)"))
            rows.append(dict(name=f"  the same against the call in a warm process, {load}",
                             value=cmd, unit="s", baseline=f"library call {lib:.2f} s",
                             ratio=f"{cmd / lib:.2f}x (target <= 1.5x; torch import ~0.8 s)"))
    report(rows, "color correct: the command against the library call",
           Path("bench-results/color_cli"), {"iters": ITERS, "seed": SEED, "pixels": J.shape},
           console)
    return 0


if __name__ == "__main__":
    sys.exit(main())
