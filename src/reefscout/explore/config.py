"""A mission's configuration and its result (Secs. 6.2.3, 6.5.1-6.5.2)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._validate import positive_float, positive_int
from ..errors import ConfigError
from .protocols import RewardModel

__all__ = ["CAMERA_FOOTPRINT_M", "MissionConfig", "MissionResult", "step_time"]

#: ``(width, height)`` in metres of what the simulated camera sees of the sea floor: a 4:3
#: image with a 60 degree horizontal field of view from the thesis' 2.5 m altitude (the
#: perception pipeline renders exactly this).  The simulated supervisor labels the image by
#: what it shows (Sec. 6.5.1), so this is the default labelling footprint.
CAMERA_FOOTPRINT_M = (round(2 * 2.5 * math.tan(math.radians(30.0)), 3),
                      round(2 * 2.5 * math.tan(math.radians(30.0)) * 0.75, 3))


@dataclass(frozen=True)
class MissionConfig:
    """One mission; defaults are the thesis' (Sec. 6.5.1) except where measurement chose
    better (the learned prior ``reward="hier"`` and ``image_features``; docs/labels.md).
    :meth:`thesis` is the thesis' model exactly."""

    mission: str = "search"  # "search" (6.2.3) or "sample" (6.5.2)
    duration_s: float = 1500.0  # T
    speed_mps: float = 0.5
    bandwidth_bps: float = 13_200.0
    query_bits: float = 400_000.0  # 50 kB JPEG
    selector: str = "ebrm"  # ebrm | recent | diversity | every | none (components.SELECTORS)
    predictor: str = "knn"  # knn | oracle (components.EXTRAPOLATORS)
    planner: str = "hotspot"  # hotspot | greedy (components.PLANNERS)
    #: the reward model (components.REWARD_MODELS): "hier" (default) learns the classes'
    #: shared prior from every label (better than the thesis' model on development and
    #: held-out worlds, docs/labels.md); "beta" is the thesis' model with the fixed ``prior``
    #: (what the reproductions of the thesis' tables fly); "logistic" Fig. 6.12's baseline
    reward: str = "hier"
    lengthscale_m: float = 3.5  # r: the area of operations is X_n dilated by r (6.4.4)
    #: re-plan the search path at least this often in stage 2 (s), as new observations change
    #: the extrapolated map Z~; None (default): only when a label changes the beliefs or the plan
    #: runs out, as Sec. 6.4.4 does (each re-plan restarts the hotspot coverage; why the
    #: default: docs/design-notes.md)
    replan_s: float | None = None
    resample_s: float = 60.0  # sample selection: re-plan the samples at least this often
    #: on a re-plan mid-way through covering a hotspot, finish it first if it is still above
    #: the new reward threshold (``HotspotPlanner.plan(keep=...)``), instead of leaving it
    #: half-covered for a new meta-trajectory
    finish_hotspots: bool = True
    min_replan_s: float = 5.0  # ... and on a new label at most this often (fast links)
    #: after a query decision that sends nothing (no image worth ``min_value``: the learned
    #: prior, once targets are known to be rare, often values every image at 0), ask the
    #: selector again only this many seconds later or once a new label has arrived; None
    #: (default): at every step while the link is idle, as Alg. 2 does.  A decision is most
    #: of a step's cost, so this bounds the cost of an idle link (docs/design-notes.md)
    query_retry_s: float | None = None
    #: Beta(alpha0, beta0) on every class's target concentration (Eq. 6.4.4; the thesis gives
    #: no values; docs/design-notes.md on the flat default)
    prior: tuple[float, float] = (1.0, 1.0)
    coarse: tuple[float, float, int] | None = None  # (width m, height m, arms); None: preset
    dense: tuple[float, float, int] | None = None
    sample_budget: int = 150  # B (6.5.2)
    baseline_sample_period_s: float = 10.0
    min_query_value: float = 0.0
    ebrm_samples: int = 16
    #: EBRM's score of a candidate: "max" of EVoI and AVoI (AsympGreedy-EBRM, the thesis'),
    #: "evoi" (Greedy-EBRM) or "avoi" (:attr:`~.query.EBRMSelector.SCORES`)
    ebrm_score: str = "max"
    #: EBRM's candidate images: "thesis" (Sec. 6.5.1) or "random"
    #: (:attr:`~.query.EBRMSelector.CANDIDATES`)
    ebrm_candidates: str = "thesis"
    #: EBRM's class exemplars among equal shares: the first seen, the most recent or a random
    #: one (:attr:`~.query.EBRMSelector.TIES`)
    exemplar_ties: str = "first"
    #: value a query's label from the time it will arrive (Sec. 6.5.1: a 50 kB image takes 30 s
    #: to 8 min), where the robot will be by then, instead of from the time it is sent
    value_at_arrival: bool = False
    #: ``(width m, height m)`` of the image footprint the supervisor labels: a location holds
    #: a target when the sea fans inside the image centred on it cover at least
    #: ``image_target_fraction`` of it, as the thesis labelled its sites (Sec. 6.5.1: "more
    #: than 5 % of the pixels"); the default is the simulated camera's footprint, so an answer
    #: says what the image sent shows.  None: the cell rule (a cell holds a target when a fan
    #: is in it: the world's own raster), the first wave's default
    image_targets: tuple[float, float] | None = CAMERA_FOOTPRINT_M
    image_target_fraction: float = 0.05
    #: what the reward model takes an answer to say: "bernoulli" (Eqs. 6.4.21-6.4.22: one
    #: draw of the image's rate ``rho^T z``) or "image" (with ``image_targets``: the image
    #: rule itself, "yes" when enough of the footprint's cells hold a target, the count set
    #: by the fraction and the target's size; :func:`~.truth.image_answer_rule`,
    #: docs/labels.md)
    answer_likelihood: str = "bernoulli"
    #: with the image rule: the robot observes at each cell the class distribution of the
    #: image footprint centred on it (what its camera sees and what the answer is about),
    #: not of the cell alone, so that a label and the observation it updates describe the
    #: same image (docs/labels.md); on a learned map, the mean over the footprint's mapped
    #: cells (:func:`~.truth.footprint_mean` with ``seen``; until 2026-12-25 a learned map was
    #: read at the cell).  False: the cell's own distribution, the thesis' (and the
    #: reproductions of its tables)
    image_features: bool = True
    #: a fixed map (ground truth) is shown to the robot with its classes in a random order per
    #: mission, as a learned topic model would number them: the presets list sand first, and
    #: Semantic Diversity's class cycle would otherwise query the least interesting classes
    #: first by construction (a semantic *source* such as the live pipeline is never reordered)
    shuffle_classes: bool = True
    #: with a learned (changing) semantic map, rebuild the reward model from every answered
    #: query on the image's *current* class distribution whenever the map is re-read, instead
    #: of applying Eqs. (6.4.21)-(6.4.22) once with the distribution the image had when its
    #: label arrived (topics drift as the model refines); a fixed map is unaffected
    relabel: bool = False
    #: when the first query may go out.  "asap": whenever the link is idle (Alg. 2), so at
    #: t = 0 the first image, the only one there is.  "survey": during the coarse survey,
    #: which no label can change (Sec. 6.4.4's stage 1 is fixed), hold the first query as
    #: long as that costs no label arriving before the survey ends: the same number arrive
    #: by then, each chosen among more images (docs/labels.md)
    first_query: str = "asap"

    @classmethod
    def thesis(cls, **kw) -> MissionConfig:
        """The thesis' model (Sec. 6.4): the fixed Beta prior on every class's concentration
        (``reward="beta"``) observed at the cell (``image_features=False``); ``kw`` sets any
        other field."""
        return cls(**{"reward": "beta", "image_features": False, **kw})

    def __post_init__(self) -> None:
        if self.mission not in ("search", "sample"):
            raise ConfigError(f"mission={self.mission!r}; expected 'search' or 'sample'")
        from .components import check_names

        check_names(self)
        if self.reward != "beta" and tuple(self.prior) != (1.0, 1.0):
            raise ConfigError(f"prior={tuple(self.prior)} sets the thesis' fixed Beta prior, "
                              f"which reward={self.reward!r} does not use (hier learns its "
                              "prior); pass reward='beta' with it")
        from .query import EBRMSelector

        for name, allowed in (("ebrm_score", EBRMSelector.SCORES),
                              ("ebrm_candidates", EBRMSelector.CANDIDATES),
                              ("exemplar_ties", EBRMSelector.TIES)):
            if getattr(self, name) not in allowed:
                raise ConfigError(f"{name}={getattr(self, name)!r}; expected one of "
                                  f"{list(allowed)}")
        if self.first_query not in ("asap", "survey"):
            raise ConfigError(f"first_query={self.first_query!r}; expected 'asap' or "
                              "'survey'")
        for name in ("duration_s", "speed_mps", "bandwidth_bps", "query_bits",
                     "lengthscale_m", "resample_s", "baseline_sample_period_s"):
            positive_float(getattr(self, name), name)
        if self.replan_s is not None:
            positive_float(self.replan_s, "replan_s")
        if self.query_retry_s is not None:
            positive_float(self.query_retry_s, "query_retry_s")
        positive_int(self.sample_budget, "sample_budget")
        if self.image_targets is not None:
            if len(self.image_targets) != 2:
                raise ConfigError(f"image_targets={self.image_targets!r}; expected (width m, "
                                  "height m)")
            for v in self.image_targets:
                positive_float(v, "image_targets")
        if self.answer_likelihood not in ("bernoulli", "image"):
            raise ConfigError(f"answer_likelihood={self.answer_likelihood!r}; expected "
                              "'bernoulli' or 'image'")
        if self.answer_likelihood == "image" and self.image_targets is None:
            raise ConfigError("answer_likelihood='image' needs image_targets (the footprint "
                              "whose answer it models)")
        if not 0 < self.image_target_fraction <= 1:
            raise ConfigError(f"image_target_fraction={self.image_target_fraction}; expected "
                              "0 < fraction <= 1")


@dataclass
class MissionResult:
    """Outcome and log of one mission.  ``found``: distinct target cells observed (search) or
    sampled (sample selection); ``found_t``: time (s) of each find; ``path``: visited cells in
    order with ``times``; ``queries``: one dict per query (sent, arrival, cell, label, value);
    ``plans``: one dict per re-plan."""

    found: int
    found_t: list
    path: np.ndarray
    times: np.ndarray
    queries: list = field(default_factory=list)
    plans: list = field(default_factory=list)
    samples: list = field(default_factory=list)
    model: RewardModel | None = None
    config: dict = field(default_factory=dict)


def step_time(a, b, cfg: MissionConfig, cell_m: float) -> float:
    """Seconds to fly from cell ``a`` to cell ``b`` (8-connected: 1 or sqrt(2) cells of
    ``cell_m`` metres) at ``cfg.speed_mps``."""
    return math.hypot(b[0] - a[0], b[1] - a[1]) * cell_m / cfg.speed_mps
