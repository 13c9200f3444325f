"""A general online-learning library (thesis ch. 5), usable without any robot part.

- problems: :class:`BernoulliBandit`, :class:`GaussianBandit`, :class:`BetaBandit`,
  :class:`BinaryOLP` (two-outcome problems: coin game, apple tasting), :class:`DynamicPricing`;
- risks (Tables 5.2-5.3): :class:`BanditBelief` (immediate risk, EVoI with the Lemma 4
  estimator, AVoI Eq. 5.4.29, epistemic and aleatoric risk); feasibility criteria
  :class:`Temporal` and :class:`Knapsack` (Defs. 10-11) with their ODOL solvers;
- EBRM policies: :class:`BayesEBRM`, :class:`EpiEBRM`, :class:`AnytimeEBRM`, :class:`TaskEBRM`,
  :class:`GreedyEBRM` (Algs. 1-2, Eq. 5.4.32);
- baselines: TS, UCB1, UCB-MOSS, MOSS-anytime, KG, KG*, KG (*) Explore, TTEI, IDS, V-IDS,
  double sampling, BPM-TS, and the exact Bayes-optimal 2-arm policy (:class:`BayesOptimal`,
  its DP table and every policy's per-decision gap to it, :func:`decision_gaps`);
- :func:`run_trials`: vectorised trials with common random numbers (5.5.1); :func:`draw_trials`
  hands the same trials to outside implementations.

Every policy acts on many independent trials at once: ``select(t) -> (trials,)`` arms,
``update(arms, rewards)``.
"""

from .bandit_risks import BanditBelief
from .bandits import BernoulliBandit, BetaBandit, GaussianBandit
from .baselines import IDS, TTEI, VIDS, DoubleSampling, KGExplore, KGStar, KGStarExplore
from .bayes_optimal import BayesOptimal, BayesOptimalTable, bayes_optimal_regret, decision_gaps
from .binary import BinaryOLP, apple_tasting, coin_game
from .ebrm import AnytimeEBRM, BayesEBRM, EBRMPolicy, EpiEBRM, GreedyEBRM, TaskEBRM
from .feasibility import Knapsack, Temporal
from .policies import (
    MOSS,
    UCB1,
    AnyMOSS,
    Greedy,
    KnowledgeGradient,
    Policy,
    ThompsonSampling,
    bernoulli_kg,
)
from .pricing import BPMTS, DynamicPricing, PricingEBRM, run_pricing_trials
from .runner import RegretSummary, draw_trials, run_trials

__all__ = ["BPMTS", "IDS", "MOSS", "TTEI", "UCB1", "VIDS", "AnyMOSS", "AnytimeEBRM",
           "BanditBelief", "BayesEBRM", "BayesOptimal", "BayesOptimalTable",
           "BernoulliBandit", "BetaBandit", "BinaryOLP",
           "DoubleSampling", "DynamicPricing", "EBRMPolicy", "EpiEBRM", "GaussianBandit",
           "Greedy", "GreedyEBRM", "KGExplore", "KGStar", "KGStarExplore", "Knapsack",
           "KnowledgeGradient", "Policy", "PricingEBRM", "RegretSummary", "TaskEBRM",
           "Temporal", "ThompsonSampling", "apple_tasting", "bayes_optimal_regret",
           "bernoulli_kg", "coin_game", "decision_gaps", "draw_trials", "run_pricing_trials",
           "run_trials"]
