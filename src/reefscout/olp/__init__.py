"""A general online-learning library (thesis ch. 5): problems, policies, a vectorised trial
runner.  Nothing here knows about robots.  (First slice: stochastic bandits and the standard
baselines; EBRM itself is not implemented yet.)"""

from .bandits import BernoulliBandit, GaussianBandit
from .policies import (
    MOSS,
    UCB1,
    AnyMOSS,
    Greedy,
    KnowledgeGradient,
    ThompsonSampling,
    bernoulli_kg,
)
from .runner import RegretSummary, run_trials

__all__ = ["MOSS", "UCB1", "AnyMOSS", "BernoulliBandit", "GaussianBandit", "Greedy",
           "KnowledgeGradient", "RegretSummary", "ThompsonSampling", "bernoulli_kg",
           "run_trials"]
