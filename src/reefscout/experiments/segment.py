"""``reefscout map segment``: score the online topic model on your own labelled photos.

The protocol (issue #26), for each photo alone:

1. the photo, resized to ``width`` pixels wide (480), is a frame looking straight down from
   ``altitude_m`` (2 m) through an ``hfov_deg`` (60 degree) pinhole onto a flat floor, mapped
   by a fresh :class:`~reefscout.semantics.TopicModel` on cells of ``cell_m`` (0.08 m):
   ``observe``, ``refine(max_sweeps=20)``, then ``sweep(30)``;
2. each pixel takes its cell's topic: the argmax of the cell's neighbourhood-smoothed topic
   mixture (the model's theta);
3. baselines on the same cells, with as many clusters as the model's map has topics: k-means
   on each cell's mean CIELAB colour (scikit-learn, 10 restarts), and LDA on each cell's word
   counts (scikit-learn's variational LDA, the same words the topic model saw, without its
   spatial smoothing);
4. with a human label mask: the adjusted mutual information (:func:`reefscout.semantics.
   metrics.ami`, Eq. 3.4.3, max normalisation) of each method's pixel labels against the
   mask's classes, over every pixel a method labels (unlabelled mask pixels are one class of
   their own).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from .._validate import class_indices, field_of_view, image_width, positive_float, positive_int
from ..errors import ShapeError

if TYPE_CHECKING:
    from ..semantics import TopicModelConfig

__all__ = ["SegmentResult", "check_mask", "check_mask_shape", "segment_image"]

#: how far a label mask's aspect ratio may differ from its photo's (relative): a mask saved at
#: another resolution is resized, one of another shape is another photo's
ASPECT_TOLERANCE = 0.02


@dataclass
class SegmentResult:
    """Pixel label maps ``(H, W)`` int (-1 where a method gives none) of the resized image,
    AMI against the mask (None without one, or with one of a single class: the adjusted
    mutual information of a constant labelling is 0 / 0), and the model's size."""

    image: np.ndarray
    topics: np.ndarray
    kmeans: np.ndarray
    lda: np.ndarray | None  # None: segmented with lda=False
    mask: np.ndarray | None
    ami: dict[str, float | None]
    n_topics: int
    n_words: int


def check_mask_shape(mask_shape: tuple[int, int], image_shape: tuple[int, int],
                     name: str = "label mask") -> None:
    """Refuse (:class:`~reefscout.errors.ShapeError`, naming both sizes) a mask of
    ``mask_shape (H', W')`` that cannot be the labels of a photo of ``image_shape (H, W)``:
    empty, or of another aspect ratio (beyond :data:`ASPECT_TOLERANCE`)."""
    (mh, mw), (h, w) = ((int(a), int(b)) for a, b in (mask_shape, image_shape))
    if mh == 0 or mw == 0:
        raise ShapeError(f"{name} has shape {(mh, mw)}; expected a non-empty mask")
    aspect, photo = mw / mh, w / h
    if abs(aspect / photo - 1) > ASPECT_TOLERANCE:
        raise ShapeError(f"{name} is {mw} x {mh} px (aspect {aspect:.3f}) but the photo is "
                         f"{w} x {h} (aspect {photo:.3f}); expected the mask of this photo, at "
                         "its size or another of the same shape")


def check_mask(mask: Any, image_shape: tuple[int, int], name: str = "label mask"
               ) -> np.ndarray:
    """``mask (H', W')`` of integer (or boolean) class indices, as an int array, if it can be
    the human labels of a photo of ``image_shape (H, W)``: the same size, or another size of
    the same aspect ratio (within :data:`ASPECT_TOLERANCE`; resized by nearest neighbour
    later); else :class:`~reefscout.errors.ShapeError` / :class:`~reefscout.errors.DTypeError`
    naming both shapes."""
    arr = class_indices(mask, name, negative=True, what="(H, W) class indices (a colour-coded "
                        "mask is read by reefscout.io.load_label_raster)")
    check_mask_shape(arr.shape, image_shape, name)
    return arr.astype(np.int32)


def _resize_labels(labels: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    return cv2.resize(labels.astype(np.int32), (shape[1], shape[0]),
                      interpolation=cv2.INTER_NEAREST)


def segment_image(image: np.ndarray, mask: np.ndarray | None = None, *, seed: int = 0,
                  width: int = 480, altitude_m: float = 2.0, hfov_deg: float = 60.0,
                  cell_m: float = 0.08, refine_sweeps: int = 20, sweeps: int = 30,
                  vocabulary=None, words: dict | None = None,
                  config: TopicModelConfig | None = None, lda: bool = True) -> SegmentResult:
    """Segment one photo ``image (H, W, 3)`` (float in [0, 1], uint8 or uint16) by the protocol
    above; ``mask (H, W)`` integer human classes of the same photo (:func:`check_mask`: its size,
    or another of the same aspect ratio, resized by nearest neighbour);
    ``vocabulary``: the ORB vocabulary (:func:`~reefscout.semantics.vocabulary.load_vocabulary`;
    default the shipped one); ``words``: :class:`~reefscout.semantics.words.WordExtractor`
    settings instead of the defaults (e.g. ``{"colour": "hue", "texture": False}``);
    ``config``: a :class:`~reefscout.semantics.TopicModelConfig` instead of the defaults;
    ``lda=False`` leaves the LDA baseline out (``lda`` and its AMI None): scikit-learn's
    variational LDA is ~90 % of the time on a photo (a 480 px real frame: 3.7 s with it,
    0.3 s without)."""
    from sklearn.cluster import KMeans
    from sklearn.decomposition import LatentDirichletAllocation

    from ..camera import CameraIntrinsics, Pose
    from ..frame import Frame
    from ..grid import GridSpec
    from ..pixels import to_float_image
    from ..semantics import TopicModel
    from ..semantics.metrics import ami

    img = to_float_image(image, rgb=True)
    width = image_width(width, "width")
    altitude_m = positive_float(altitude_m, "altitude_m")
    cell_m = positive_float(cell_m, "cell_m")
    field_of_view(hfov_deg)
    refine_sweeps = positive_int(refine_sweeps, "refine_sweeps", allow_zero=True)
    sweeps = positive_int(sweeps, "sweeps", allow_zero=True)
    if mask is not None:
        mask = check_mask(mask, img.shape[:2])
    h = max(8, round(img.shape[0] * width / img.shape[1]))
    img = np.clip(cv2.resize(img, (width, h), interpolation=cv2.INTER_AREA), 0, 1)
    K = CameraIntrinsics.from_fov(width, h, hfov_deg)
    rng_m = K.z_to_range(np.full((h, width), altitude_m, np.float32))
    frame = Frame(img, rng_m, np.ones((h, width), bool), Pose.look_down(0.0, 0.0, 0.0), K, 0.0)
    pts, uv = frame.points_world()
    lo, hi = pts[:, :2].min(0) - cell_m, pts[:, :2].max(0) + cell_m
    grid = GridSpec.from_extent(*(hi - lo), cell_m, tuple(lo))
    from ..semantics.model import default_extractor

    model = TopicModel(grid, config, rng=np.random.default_rng(seed),
                       extractor=default_extractor(grid, vocabulary, **(words or {})))
    model.observe(frame)
    model.refine(max_sweeps=refine_sweeps)
    model.sweep(sweeps)
    # pixel -> grid cell -> model cell (one frame: one time and z bin per grid cell)
    rc = grid.world_to_cell(pts[:, :2])
    flat = grid.ravel(rc)
    id_map = np.full(grid.n_cells, -1, np.int64)
    id_map[grid.ravel(model.cell_rc)] = np.arange(model.n_cells)
    cid = id_map[flat]
    theta = model._theta(np.arange(model.n_cells))
    cell_topic = np.append(theta.argmax(1), -1)
    topics = np.full((h, width), -1, np.int64)
    topics[uv[:, 1], uv[:, 0]] = cell_topic[cid]
    k = max(2, len(np.unique(topics[topics >= 0])))
    # baselines on the same cells: mean CIELAB per cell, word counts per cell
    lab = cv2.cvtColor(img, cv2.COLOR_RGB2Lab).reshape(-1, 3)[uv[:, 1] * width + uv[:, 0]]
    used = cid >= 0
    cells = np.unique(cid[used])
    pos = np.searchsorted(cells, cid[used])
    mean_lab = np.zeros((len(cells), 3))
    np.add.at(mean_lab, pos, lab[used])
    mean_lab /= np.bincount(pos, minlength=len(cells))[:, None]
    km = KMeans(n_clusters=min(k, len(cells)), n_init=10, random_state=seed).fit(mean_lab)
    kmeans = np.full((h, width), -1, np.int64)
    v, u = uv[used, 1], uv[used, 0]
    kmeans[v, u] = km.labels_[pos]
    n = model.n_words
    lda_map = None
    if lda:
        counts = np.zeros((model.n_cells, model.V))
        np.add.at(counts, (model.cell[:n], model.word[:n]), 1.0)
        lda_model = LatentDirichletAllocation(n_components=k, random_state=seed,
                                              learning_method="batch", max_iter=50)
        cell_lda = lda_model.fit_transform(counts[cells]).argmax(1)
        lda_map = np.full((h, width), -1, np.int64)
        lda_map[v, u] = cell_lda[pos]
    m = None if mask is None else _resize_labels(mask, (h, width))
    scores: dict[str, float | None] = {"topic model": None, "k-means (CIELAB)": None,
                                       "LDA": None}
    if m is not None and len(np.unique(m)) > 1:  # one class: AMI is 0 / 0, nothing to score
        for name, pred in (("topic model", topics), ("k-means (CIELAB)", kmeans),
                           ("LDA", lda_map)):
            if pred is None:
                continue
            ok = pred >= 0
            scores[name] = float(ami(m[ok], pred[ok])) if ok.any() else None
    return SegmentResult(img, topics, kmeans, lda_map, m, scores, model.n_topics, n)


def overlay_figure(name: str, res: SegmentResult, path: Path) -> Path:
    """The photo, the topic model's, k-means' and LDA's segmentations (and the mask)."""
    from .._plot import pyplot

    plt = pyplot()
    panels: list[tuple[str, Any]] = [("photo", res.image)]
    for title, lab in (("topic model", res.topics), ("k-means (CIELAB)", res.kmeans),
                       ("LDA", res.lda)):
        if lab is None:
            continue
        s = res.ami.get(title)
        panels.append((title + (f"  AMI {s:.3f}" if s is not None else ""), lab))
    if res.mask is not None:
        panels.append(("human labels", res.mask))
    cmap = plt.get_cmap("tab20")
    fig, axes = plt.subplots(1, len(panels), figsize=(3.2 * len(panels), 3.0), squeeze=False)
    grey = res.image.mean(-1, keepdims=True)
    grey = np.repeat(grey / max(float(grey.max()), 1e-9), 3, -1)
    for ax, (title, data) in zip(axes[0], panels, strict=True):
        if data.ndim == 3:
            ax.imshow(data)
        else:
            colour = cmap(np.maximum(data, 0) % 20)[..., :3]
            ax.imshow(np.where(data[..., None] >= 0, 0.35 * grey + 0.65 * colour, 0.5 * grey))
        ax.set_title(title, fontsize=8)
        ax.axis("off")
    fig.suptitle(name, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
