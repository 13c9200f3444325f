"""The online-learning experiments of thesis Sec. 5.5 and App. A.2.

Every experiment is a list of *settings* (a bandit, a horizon, trials, algorithms).  Trials are
split into chunks run through :func:`reefscout.parallel.run_jobs` (local processes or a Dask
cluster); within a chunk every algorithm sees the same hidden parameters and outcomes (5.5.1).
Each experiment writes ``results.csv``, ``table.md``, ``meta.json`` and, where the thesis
shows curves, ``figures/*.png``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._plot import pyplot
from .._validate import positive_int
from ..errors import ConfigError
from ..olp import (
    MOSS,
    UCB1,
    AnyMOSS,
    BernoulliBandit,
    GaussianBandit,
    KnowledgeGradient,
    ThompsonSampling,
    run_trials,
)
from ..olp.bandits import BetaBandit
from ..olp.baselines import IDS, TTEI, VIDS, DoubleSampling, KGExplore, KGStar, KGStarExplore
from ..olp.bayes_optimal import BayesOptimal, cached_table, decision_gaps
from ..olp.ebrm import AnytimeEBRM, BayesEBRM, EpiEBRM, GreedyEBRM, TaskEBRM, with_samples
from ..olp.runner import RegretSummary
from ..parallel import run_jobs
from .output import ExperimentOutput, mean_half

__all__ = ["ALGORITHMS", "EXPERIMENTS", "run_experiment"]

ALGORITHMS = {"Bayes-EBRM": BayesEBRM, "Anytime-EBRM": AnytimeEBRM, "Epi-EBRM": EpiEBRM,
              "Greedy-EBRM": GreedyEBRM, "UCB-MOSS": MOSS, "KG": KnowledgeGradient,
              "KG*": KGStar, "IDS": IDS, "V-IDS": VIDS, "TS": ThompsonSampling,
              "Any-MOSS": AnyMOSS, "UCB1": UCB1, "KG Explore": KGExplore,
              "KG* Explore": KGStarExplore, "TTEI": TTEI, "DS": DoubleSampling,
              "Bayes-optimal (DP)": BayesOptimal}
BERNOULLI_ALGS = ("Bayes-EBRM", "UCB-MOSS", "KG", "KG*", "Anytime-EBRM", "IDS", "V-IDS", "DS",
                  "TS", "Any-MOSS", "UCB1")
GAUSSIAN_ALGS = ("Bayes-EBRM", "UCB-MOSS", "KG", "KG*", "Anytime-EBRM", "V-IDS", "DS", "TS",
                 "Any-MOSS", "UCB1")
BAI_ALGS = ("Epi-EBRM", "KG Explore", "KG* Explore", "TTEI", "UCB1", "UCB-MOSS", "TS")


def _policy(name: str):
    """An algorithm class by name; ``"Task-EBRM (N=500)"`` and ``"Bayes-EBRM (10)"`` (Lemma 4
    with 10 samples) are built on the fly (inside the worker: generated classes do not
    pickle)."""
    if name in ALGORITHMS:
        return ALGORITHMS[name]
    if name.startswith("Task-EBRM (N="):
        return TaskEBRM.with_post(int(name.split("=")[1].rstrip(")")))
    if name.startswith("Bayes-EBRM ("):
        return with_samples(BayesEBRM, int(name.split("(")[1].rstrip(")")))
    raise ConfigError(f"unknown algorithm {name!r}; expected one of {list(ALGORITHMS)}")


@dataclass(frozen=True)
class Setting:
    """One bandit run: ``published`` maps algorithm -> (mean, SE or None) from the thesis."""

    label: str
    problem: object
    horizon: int
    trials: int
    algorithms: tuple
    published: dict = field(default_factory=dict)
    means: tuple | None = None
    checkpoints: tuple = ()
    post: int = 0


def _chunk(params, rng):
    """``params = (setting, trials, turns)``: ``turns`` is None, or (a chunk run in this
    process) a ``progress(done, total)`` told of the turns played."""
    setting, n, turns = params
    res = run_trials(setting.problem, [_policy(a) for a in setting.algorithms],
                     setting.horizon, n, rng,
                     means=None if setting.means is None else np.array(setting.means),
                     checkpoints=setting.checkpoints, post=setting.post, progress=turns)
    return [(r.regret, r.seconds_per_decision, r.curves, r.turn_seconds) for r in res]


def _run_setting(setting: Setting, seed: int, cluster, progress, chunk: int = 250
                 ) -> list[RegretSummary]:
    n = setting.trials
    sizes = [min(chunk, n - i) for i in range(0, n, chunk)]
    turns = None
    if progress and len(sizes) == 1 and cluster is None:  # one chunk runs here: its turns
        def turns(d, t):
            progress(f"{setting.label}: {d}/{t} turns")
    out = run_jobs(_chunk, [(setting, c, turns) for c in sizes], seed=seed, cluster=cluster,
                   backend="process" if len(sizes) > 1 else "serial",
                   progress=(lambda d, t: progress(f"{setting.label}: {d}/{t} chunks"))
                   if progress and len(sizes) > 1 else None)
    summaries = []
    for k, name in enumerate(setting.algorithms):
        regret = np.concatenate([o[k][0] for o in out])
        dt = float(np.mean([o[k][1] for o in out]))
        curves = {m: np.concatenate([o[k][2][m] for o in out], axis=1)
                  for m in (out[0][k][2] or {})}
        turn_s = np.mean([o[k][3] for o in out], axis=0)  # per decision per trial, per turn
        summaries.append(RegretSummary(name, regret, dt, setting.checkpoints, curves,
                                       turn_seconds=turn_s))
    return summaries


def _rows(exp: ExperimentOutput, setting: Setting, res: list[RegretSummary]) -> None:
    for s in res:
        lo, hi = s.ci95()
        pub = setting.published.get(s.name)
        row = dict(setting=setting.label, algorithm=s.name, mean=s.mean, sem=s.sem,
                   ci95=f"[{lo:.1f}, {hi:.1f}]",
                   **{f"p{q}": v for q, v in s.percentiles().items()},
                   published="" if pub is None else pub[0],
                   agrees="" if pub is None else _agrees(s, pub),
                   us_per_decision=s.seconds_per_decision * 1e6)
        if "epistemic" in s.curves:
            row["final_epistemic"] = float(s.curves["epistemic"][-1].mean())
            row["final_log_uncertainty"] = float(s.curves["log_uncertainty"][-1].mean())
            row["final_task_regret"] = float(s.curves["task_regret"][-1].mean())
            row["final_expected_task_regret"] = float(
                s.curves["expected_task_regret"][-1].mean())
        exp.add(**row)


def _agrees(s: RegretSummary, pub) -> str:
    """Within the 95 % interval of the difference (our SE and the published SE if known)."""
    mean, se = pub
    half = 1.959964 * np.hypot(s.sem, se or 0.0)
    return "yes" if abs(s.mean - mean) <= half else f"no ({s.mean - mean:+.1f})"


def _plot_curves(exp: ExperimentOutput, res: list[RegretSummary], metrics, fname: str,
                 title: str) -> None:
    if not res or not res[0].checkpoints:
        return
    plt = pyplot()
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 4))
    axes = np.atleast_1d(axes)
    t = np.array(res[0].checkpoints)
    labels = {"regret": "Bayes regret", "epistemic": "epistemic uncertainty",
              "log_uncertainty": "log uncertainty ln(1 - max P(best))",
              "task_regret": "task regret (failures)"}
    for ax, m in zip(axes, metrics, strict=True):
        for s in res:
            mean, half = s.curve(m)
            y = mean / t if m == "regret" else mean
            hy = half / t if m == "regret" else half
            ax.plot(t, y, label=s.name)
            ax.fill_between(t, y - hy, y + hy, alpha=0.2)
        ax.set_xlabel("turn t")
        ax.set_ylabel("average regret per turn" if m == "regret" else labels[m])
        if m in ("regret", "epistemic"):
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(exp.figure_path(fname), dpi=120)
    plt.close(fig)


def _ticks(horizon: int, n: int = 25) -> tuple:
    return tuple(int(v) for v in np.unique(np.geomspace(1, horizon, n).round()))


# -- the experiments --------------------------------------------------------------------
P511 = {"Bayes-EBRM": (17.2, 0.3), "UCB-MOSS": (51.2, 0.2), "KG": (51.0, 1.5),
        "KG*": (18.4, 0.6), "Anytime-EBRM": (19.8, 0.4), "IDS": (18.0, 0.4),
        "V-IDS": (18.1, 0.4), "DS": (23.5, 0.4), "TS": (28.4, 0.3), "Any-MOSS": (53.9, 0.2),
        "UCB1": (133.6, 0.4)}
P512 = {"Bayes-EBRM": (49.6, 0.6), "UCB-MOSS": (51.2, 0.6), "KG": (63.0, 1.7),
        "KG*": (52.4, 1.3), "Anytime-EBRM": (57.2, 0.8), "V-IDS": (58.4, 1.7),
        "DS": (66.5, 0.8), "TS": (69.5, 0.5), "Any-MOSS": (58.0, 0.8), "UCB1": (94.4, 0.4)}
HORIZONS_5_13 = (10, 25, 50, 75, 100, 250, 500, 750, 1000, 2000)
P513 = {"Bayes-EBRM": (9.1, 14.8, 19.7, 23.1, 24.9, 33.5, 40.8, 45.4, 46.6, 58.1),
        "UCB-MOSS": (15.3, 21.2, 26.2, 29.2, 31.1, 38.0, 43.2, 46.0, 49.6, 57.2),
        "KG": (9.1, 15.0, 19.8, 23.6, 25.7, 36.0, 42.1, 53.6, 61.5, 83.7),
        "KG*": (9.1, 14.9, 19.8, 23.6, 25.7, 34.9, 40.3, 47.8, 51.6, 61.3),
        "Anytime-EBRM": (9.3, 15.3, 21.4, 25.9, 29.3, 39.9, 45.9, 51.7, 54.6, 67.8),
        "V-IDS": (9.8, 16.1, 21.1, 24.5, 27.3, 36.7, 48.2, 52.8, 58.3, 68.4),
        "TS": (12.1, 21.8, 29.8, 34.7, 37.9, 49.4, 58.2, 64.3, 67.8, 80.6),
        "DS": (12.0, 21.6, 29.2, 34.1, 37.0, 47.9, 54.6, 61.5, 65.0, 76.6),
        "Any-MOSS": (15.3, 20.9, 25.5, 28.9, 30.9, 40.1, 47.0, 51.7, 56.3, 67.3),
        "UCB1": (15.3, 24.1, 34.3, 40.9, 45.9, 63.0, 77.5, 86.5, 93.4, 112.5)}


def _settings(name: str, trials: int | None, quick: bool) -> tuple[list[Setting], str]:
    def n(full: int, q: int = 200) -> int:
        return trials or (q if quick else full)

    if name == "table-5.11":
        return [Setting("Bernoulli K=10 T=1000", BernoulliBandit(10), 1000, n(2000),
                        BERNOULLI_ALGS, P511)], "Table 5.11"
    if name == "table-5.12":
        return [Setting("Gaussian K=10 T=1000", GaussianBandit(10), 1000, n(5000),
                        GAUSSIAN_ALGS, P512)], "Table 5.12"
    if name == "table-5.13":
        hs = HORIZONS_5_13[:5] if quick else HORIZONS_5_13
        return [Setting(f"Gaussian K=10 T={h}", GaussianBandit(10), h, n(2000, 100),
                        GAUSSIAN_ALGS, {a: (v[i], None) for a, v in P513.items()})
                for i, h in enumerate(hs)], "Table 5.13"
    if name == "table-5.14":
        out = [Setting("2 arms, mu = [0.4, 0.6], T=200", BernoulliBandit(2), 200, n(10_000),
                       ("UCB1", "TS", "Bayes-EBRM", "Anytime-EBRM", "UCB-MOSS"),
                       {"UCB1": (10.2, None), "TS": (5.5, None), "Bayes-EBRM": (3.8, None),
                        "Anytime-EBRM": (4.2, None), "UCB-MOSS": (7.4, None)},
                       means=(0.4, 0.6))]
        if not quick:
            out.append(Setting("10 arms, Beta(1,1), T=10^4", BernoulliBandit(10), 10_000,
                               n(10_000), ("UCB1", "TS", "Bayes-EBRM", "Anytime-EBRM",
                                           "UCB-MOSS"),
                               {"UCB1": (357.7, None), "TS": (46.3, None),
                                "Bayes-EBRM": (32.8, None), "Anytime-EBRM": (37.2, None),
                                "UCB-MOSS": (99.4, None)}))
        return out, "Table 5.14 (untuned rows)"
    if name == "two-arm":
        return [Setting("2 arms, Beta(1,1), T=200", BernoulliBandit(2), 200, n(20_000, 2000),
                        ("Bayes-optimal (DP)", "Bayes-EBRM", "Anytime-EBRM", "Epi-EBRM", "KG*",
                         "V-IDS", "TS", "UCB-MOSS", "UCB1"), checkpoints=_ticks(200))], \
            "App. A.2, Fig. A.1"
    if name == "gauss-5":
        return [Setting("Gaussian K=5 T=100", GaussianBandit(5), 100, n(2000),
                        ("Bayes-EBRM", "Anytime-EBRM", "Epi-EBRM", "KG", "KG*", "V-IDS", "TS",
                         "TTEI", "UCB-MOSS"), checkpoints=_ticks(100))], "App. A.2, Fig. A.2"
    if name == "beta-10":
        T = 1000 if quick else 10_000
        return [Setting(f"Beta bandit K=10 nu=1 T={T}", BetaBandit(10, nu=1.0), T, n(2000, 100),
                        ("Bayes-EBRM", "Anytime-EBRM", "Epi-EBRM", "TS", "UCB-MOSS"),
                        checkpoints=_ticks(T))], "App. A.2, Fig. A.3"
    if name == "bai":
        return [Setting("Bernoulli K=10 T=1000 (BAI)", BernoulliBandit(10), 1000, n(1000),
                        (*BAI_ALGS, "Bayes-EBRM"), checkpoints=_ticks(1000)),
                Setting("Gaussian K=10 T=1000 (BAI)", GaussianBandit(10), 1000, n(1000),
                        (*BAI_ALGS, "Bayes-EBRM"), checkpoints=_ticks(1000))], \
            "Best-arm identification, Figs. 5.5b/5.6b"
    if name == "samples":
        algs = ("Bayes-EBRM", "Bayes-EBRM (1)", "Bayes-EBRM (10)", "Bayes-EBRM (100)", "TS",
                "KG*", "V-IDS")
        return [Setting("Bernoulli K=10 T=1000", BernoulliBandit(10), 1000, n(1000), algs),
                Setting("Gaussian K=10 T=1000", GaussianBandit(10), 1000, n(1000), algs)], \
            "Fig. 5.7: Lemma 4 sample count (exact = closed-form EVoI)"
    if name == "trial":
        out = []
        for post in (0, 500, 2500, 25_000):
            algs = (f"Task-EBRM (N={post})", "Bayes-EBRM", "Epi-EBRM", "Anytime-EBRM", "DS", "TS",
                    "TTEI", "UCB-MOSS", "Any-MOSS", "UCB1")
            out.append(Setting(f"trial N={post}", BernoulliBandit(4), 423, n(2000),
                               algs, means=(0.3, 0.3, 0.3, 0.5), checkpoints=(423,),
                               post=post))
        return out, "Figs. 5.1/5.8: clinical trial, task regret over 423 + N patients"
    raise ConfigError(f"unknown experiment {name!r}; expected one of {EXPERIMENTS}")


EXPERIMENTS = ("table-5.11", "table-5.12", "table-5.13", "table-5.14", "two-arm", "gauss-5",
               "beta-10", "bai", "samples", "trial", "pricing")


def run_experiment(name: str, out: Path, *, seed: int = 0, trials: int | None = None,
                   quick: bool = False, cluster: str | None = None, progress=None) -> Path:
    """Run experiment ``name`` (one of :data:`EXPERIMENTS`) into ``out``; returns ``out``."""
    if trials is not None:
        positive_int(trials, "trials")  # before anything is written
    if name == "pricing":
        from .pricing import run_pricing

        return run_pricing(out, seed=seed, trials=trials, quick=quick, cluster=cluster,
                           progress=progress)
    settings, title = _settings(name, trials, quick)
    exp = ExperimentOutput(out, f"olp-{name}", seed,
                           {"experiment": name, "quick": quick,
                            "settings": [dict(label=s.label, problem=repr(s.problem),
                                              horizon=s.horizon, trials=s.trials,
                                              algorithms=list(s.algorithms), means=s.means,
                                              post=s.post) for s in settings]})
    all_res = []
    for i, s in enumerate(settings):
        res = _run_setting(s, seed + 1000 * i, cluster, progress)
        _rows(exp, s, res)
        all_res.append((s, res))
    _figures(name, exp, all_res)
    notes = ("Bayes regret = sum_t (max mu - mu_a_t), mean over trials with 95 % interval; "
             "'published' = thesis value (SE where given; KG*/IDS/V-IDS are Russo & Van Roy's); "
             "'agrees' = within the 95 % interval of the difference. DS (Urteaga & Wiggins "
             "2018) uses N = log(1 / p_FA) candidates (the paper gives only N ~ log(1 / p_FA)); "
             "it comes out below the published rows.")
    if name == "two-arm":
        notes += "\n\n" + _two_arm_gaps(exp, settings[0], all_res[0][1], seed, quick)
    if name == "trial":
        notes += "\n\n" + _trial_notes(all_res)
    return exp.save(f"{title}: Bayes regret", notes=notes)


GAP_ALGS = ("Bayes-EBRM", "Anytime-EBRM", "KG*", "V-IDS", "TS")
GAP_PHASES = ((0, 10), (10, 25), (25, 50), (50, 100), (100, 150), (150, 200))


def _two_arm_gaps(exp: ExperimentOutput, setting: Setting, res, seed: int, quick: bool) -> str:
    """The exact optimum, and where each algorithm loses to it: decision gaps
    ``V*(s) - Q*(s, a)`` along its own trajectories, summed (performance-difference lemma), by
    phase and by kind (pulling a lower-mean arm = exploring), and how often each explores
    turn by turn beside the optimum itself (Fig. A.1's "switches from exploration to
    exploitation").  Writes ``gaps.csv``, ``explore.csv`` and ``figures/excess_regret.png``;
    returns the notes' text."""
    T = setting.horizon
    table = cached_table(T)
    opt = table.regret
    exp.add(setting=setting.label, algorithm="Bayes-optimal (exact DP)", mean=opt,
            ci95="exact")
    n = min(setting.trials, 400 if quick else 4000)
    rows, curves = [], {}
    lines = [f"Exact Bayes-optimal regret {opt:.4f} (DP).  Excess regret over it from the "
             f"decision gaps V*(s) - Q*(s, a) along each algorithm's own trajectories ({n} "
             "trials; the performance-difference lemma makes their sum an unbiased, low-"
             "variance estimate of the excess), split by phase of turns, and the share of it "
             "lost on exploring decisions (pulling the arm of lower posterior mean):", "",
             "| algorithm | excess [95 %] | ratio to optimal | "
             + " | ".join(f"t {a}-{b}" for a, b in GAP_PHASES) + " | lost exploring |",
             "|---|---|---|" + "---|" * len(GAP_PHASES) + "---|"]
    explore = {}
    for name in (BayesOptimal.name, *GAP_ALGS):  # the same seed: same means and outcomes
        d = decision_gaps(table, _policy(name), n,
                          np.random.default_rng(np.random.SeedSequence([seed, 2])))
        g, e = d["gaps"], d["explore"]
        explore[name] = e.mean(1)
        if name == BayesOptimal.name:  # its gaps are zero: only its exploration is shown
            continue
        m, h = mean_half(g.sum(0))
        phase = [g[a:b].sum(0).mean() for a, b in GAP_PHASES]
        share = (g * e).sum(0).mean() / m if m > 0 else 0.0
        rows.append(dict(algorithm=name, excess=m, ci95_half=h, ratio=(opt + m) / opt,
                         explore_share=share,
                         **{f"t{a}_{b}": v for (a, b), v in zip(GAP_PHASES, phase,
                                                                strict=True)}))
        curves[name] = g.mean(1).cumsum()
        lines.append(f"| {name} | {m:.3f} [{m - h:.3f}, {m + h:.3f}] | {(opt + m) / opt:.3f} | "
                     + " | ".join(f"{v:.3f}" for v in phase) + f" | {100 * share:.0f} % |")
    exp.write_rows("gaps.csv", rows)
    exp.write_rows("explore.csv", [dict(turn=t + 1, **{k: float(v[t]) for k, v in
                                                       explore.items()}) for t in range(T)])
    lines += ["", "Share of trials exploring (pulling the arm of lower posterior mean), by "
              "phase of turns:", "",
              "| algorithm | " + " | ".join(f"t {a}-{b}" for a, b in GAP_PHASES) + " |",
              "|---|" + "---|" * len(GAP_PHASES)]
    lines += [f"| {name} | " + " | ".join(f"{v[a:b].mean():.3f}" for a, b in GAP_PHASES)
              + " |" for name, v in explore.items()]
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    for name, c in curves.items():
        ax.plot(np.arange(1, T + 1), c, label=name)
    ax.set_xlabel("turn t")
    ax.set_ylabel("cumulative excess regret over Bayes-optimal")
    ax.set_title(f"{setting.label}: where the regret is lost")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    w = 5  # turns per moving average
    for name, v in explore.items():
        bx.plot(np.arange(w, T + 1), np.convolve(v, np.ones(w) / w, "valid"), label=name,
                **({"color": "k", "lw": 2} if name == BayesOptimal.name else {}))
    bx.set_xlabel("turn t")
    bx.set_ylabel(f"share of trials exploring ({w}-turn mean)")
    bx.set_yscale("log")
    bx.set_title("exploration, turn by turn")
    bx.grid(alpha=0.3)
    bx.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(exp.figure_path("excess_regret.png"), dpi=120)
    plt.close(fig)
    ebrm = next(r for r in rows if r["algorithm"] == "Bayes-EBRM")
    lines += ["", f"Bayes-EBRM / Bayes-optimal = {ebrm['ratio']:.3f} "
                  f"(+-{ebrm['ci95_half'] / opt:.3f}); target <= 1.10."]
    return "\n".join(lines)


def _trial_notes(all_res) -> str:
    """Which algorithm has the least task regret at each N, by both measures (Fig. 5.8)."""
    lines = ["Task regret = failures among the 423 trial patients + the N post-trial patients "
             "who all get the arm of largest posterior mean.  'realized': the post-trial part "
             "against the true means (one wrong final choice costs 0.2 N failures, so it is "
             "noisy); 'expected': the post-trial part the final posterior expects, N x "
             "epistemic uncertainty (the x-axis of Fig. 5.1).  Least mean [95 % interval] "
             "and the runner-up, and Task-EBRM minus the best other algorithm, paired by "
             "trial (every algorithm sees the same outcomes):"]
    for s, res in all_res:
        for metric, label in (("task_regret", "realized"), ("expected_task_regret",
                                                            "expected")):
            v = {r.name: r.curves[metric][-1] for r in res}
            order = sorted(v, key=lambda k: v[k].mean())
            parts = []
            for k in order[:2]:
                m, h = mean_half(v[k])
                parts.append(f"{k} {m:.1f} [{m - h:.1f}, {m + h:.1f}]")
            task = next((k for k in v if k.startswith("Task-EBRM")), None)
            if task is not None:
                other = next(k for k in order if k != task)
                m, h = mean_half(v[task] - v[other])
                parts.append(f"Task-EBRM - {other}: {m:+.2f} [{m - h:+.2f}, {m + h:+.2f}]")
            lines.append(f"- {s.label}, {label}: " + "; ".join(parts))
    return "\n".join(lines)


def _figures(name: str, exp: ExperimentOutput, all_res) -> None:
    for s, res in all_res:
        if not s.checkpoints or len(s.checkpoints) < 2:
            continue
        tag = s.label.replace(" ", "_").replace(",", "").replace("=", "").replace("^", "")
        _plot_curves(exp, res, ("regret", "epistemic", "log_uncertainty"), f"{tag}.png",
                     s.label)
    if name == "trial":
        plt = pyplot()
        metrics = (("task_regret", "task regret (failed treatments)"),
                   ("expected_task_regret", "expected task regret\n(post-trial part = N x "
                                            "epistemic)"))
        fig, axes = plt.subplots(2, len(all_res), figsize=(4.5 * len(all_res), 7.5),
                                 squeeze=False)
        for col, (s, res) in enumerate(all_res):
            for row, (metric, ylabel) in enumerate(metrics):
                ax = axes[row, col]
                for r in res:
                    (ex, hx), (ey, hy) = (mean_half(r.curves["epistemic"][-1] * 1e3),
                                          mean_half(r.curves[metric][-1]))
                    ax.errorbar(ex, ey, xerr=hx, yerr=hy, fmt="o", label=r.name)
                ax.set_xlabel("epistemic uncertainty x 1e3")
                ax.set_ylabel(ylabel)
                ax.set_title(s.label)
                ax.grid(alpha=0.3)
        axes[0, 0].legend(fontsize=6)
        fig.tight_layout()
        fig.savefig(exp.figure_path("trial_task_regret.png"), dpi=120)
        plt.close(fig)
    if name == "samples":
        plt = pyplot()
        fig, axes = plt.subplots(1, len(all_res), figsize=(5.5 * len(all_res), 4),
                                 squeeze=False)
        for ax, (s, res) in zip(axes[0], all_res, strict=True):
            for r in res:
                ts = r.turn_seconds * 1e6
                w = max(1, len(ts) // 50)  # 50-turn-ish moving average: timings are noisy
                smooth = np.convolve(ts, np.ones(w) / w, mode="valid")
                ax.plot(np.arange(len(smooth)) + (w + 1) / 2, smooth, label=r.name)
            ax.set_yscale("log")
            ax.set_xlabel("turn t")
            ax.set_ylabel("us per decision per trial")
            ax.set_title(f"{s.label}: decision time (Fig. 5.7b/d)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
        fig.tight_layout()
        fig.savefig(exp.figure_path("decision_time.png"), dpi=120)
        plt.close(fig)
