"""``reefscout vocab``: visual vocabularies (the ORB words of the topic model) from your own
images."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from ..errors import InputError
from ._common import console, progress_bar

vocab_app = typer.Typer(help="Visual vocabularies for the topic model's ORB words.",
                        no_args_is_help=True)


@vocab_app.command("build")
def vocab_build(
    images: list[Path] = typer.Argument(..., help="Images (PNG/JPEG/TIFF) or folders of them: "
                                        "underwater imagery like what will be mapped."),
    out: Path = typer.Option(..., "--out", "-o", help="Vocabulary file (.npz)."),
    words: int = typer.Option(256, help="Vocabulary size (the shipped one has 256)."),
    width: int = typer.Option(640, help="Images are resized to this width first (the scale "
                              "the words are extracted at)."),
    per_image: int = typer.Option(500, help="ORB features per image."),
    seed: int = typer.Option(0, min=0),
) -> None:
    """Build an ORB vocabulary by Hamming k-medians over the images' descriptors; use it with
    --vocab on `map build`, `map segment` and `survey map`.

    Example: reefscout vocab build dives/*/images -o vocab/myreef.npz
    """
    from .._validate import image_width, positive_int
    from ..io import load_image, write_json
    from ..io.images import image_files
    from ..runinfo import run_metadata
    from ..semantics.vocabulary import build_vocabulary, image_descriptors

    words = positive_int(words, "--words")
    positive_int(per_image, "--per-image")
    image_width(width, "--width")
    files = image_files(images)
    if out.suffix.lower() != ".npz":
        raise InputError(f"--out {out}: expected a .npz file")
    descs = []
    with progress_bar() as prog:
        task = prog.add_task("descriptors", total=len(files))
        for f in files:
            descs.append(image_descriptors(load_image(f), width=width, n_orb=per_image))
            prog.advance(task)
    d = np.concatenate(descs)
    if len(d) < words:
        raise InputError(f"{len(files)} images gave {len(d)} ORB descriptors for {words} "
                         "words; give more (or more textured) images, or fewer --words")
    with console.status(f"clustering {len(d)} descriptors into {words} words"):
        vocab = build_vocabulary(d, words, np.random.default_rng(seed))
    vocab.save(out)
    write_json(out.with_suffix(".json"), run_metadata(seed, {
        "images": [str(f) for f in files], "words": words, "width": width,
        "per_image": per_image, "descriptors": len(d)}))
    console.print(f"wrote {out} ({words} words from {len(d)} descriptors of {len(files)} "
                  f"images) and {out.with_suffix('.json')}")
