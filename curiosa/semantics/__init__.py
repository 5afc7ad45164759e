"""Learning what words mean (thesis ch. 4; spec §9).

- :mod:`.core`: observations, interpretations, beliefs (Eq. 25 checked), Algorithm 4;
- :mod:`.classifier`: the Bayesian classifier of the fitness (reject option, area share)
  and the EM refinement of the word models (:func:`.classifier.mixture_words`);
- :mod:`.beliefs`: Algorithm 5, fitness (Eq. 26), crossover, mutation on
  :mod:`curiosa.evolution`;
- :mod:`.learner`: the :class:`WordLearner` estimator;
- :mod:`.baselines`: cross-situational counting, nearest centroid, a mixture by EM;
- :mod:`.coil`: colour words on COIL-100;
- :mod:`.sensors`: several sensors at once (§4.5).
"""

from .beliefs import BeliefProblem
from .classifier import GaussianWords, mixture_words
from .core import (
    Belief,
    Corpus,
    Interpretation,
    Observation,
    ObservationError,
    WordError,
    detect_ambiguity,
)
from .learner import LEARNER_CONFIGS, Question, WordLearner

__all__ = [
    "LEARNER_CONFIGS",
    "Belief",
    "BeliefProblem",
    "Corpus",
    "GaussianWords",
    "Interpretation",
    "Observation",
    "ObservationError",
    "Question",
    "WordError",
    "WordLearner",
    "detect_ambiguity",
    "mixture_words",
]
