"""``WordLearner``: learning what words mean from observations (thesis ch. 4).

scikit-learn style: parameters in ``__init__``, learned state in attributes with a
trailing underscore (``words_``, ``belief_``, ``classifier_``, ``fitness_``,
``history_``, ``ambiguous_``, ``fit_seconds_``).

Two configurations (spec §11):

- ``"thesis"``: Algorithm 5 as printed (one shared pool, distances normalised by the
  largest distance between features, the farthest-feature seed), every feature naming
  its most probable word (no reject option, no area share), Algorithm 4 on pairs only.
- ``"default"``: proximity measured on a fixed scale (features farther than
  ``proximity`` = 20 ΔE from X(u) never join it); one pool of candidate features per
  word (a feature one word turned down can still be claimed by another); seeds of
  interpretations drawn by area x cross-situational specificity (how much of the
  feature's neighbourhood was seen with the word); a word is said when the features it
  wins cover at least a per-word share of the subject's area, learned with the belief
  (margin-maximising threshold, at the geometric mean of the widest gap:
  ``log_margin``); singleton utterance sets count as disambiguating; a belief is scored
  on *held-out* descriptions (``score="held_out"``: every training observation described
  by the classifier fitted without its own features, thresholds learned from those), so
  the GA prefers meanings that carry over to new objects; after the search the word
  models are refined by EM over every feature, each shared among the words said with it,
  starting from the best belief (``refine="em"``: full-covariance Gaussians, priors by
  weight, a ridge of ``shrink`` = 0.2 of the features' variance; COIL-100 colour words
  58 -> 67 %, warm / cool / neutral 62 -> 73 %, 10 x 5-fold CV). The reject option, a
  kernel-density classifier, per-view description rules, a consistency term in the
  fitness, description by elimination and mute words are available (``reject``,
  ``classifier="kernel"``, ``views="majority"`` / ``"learned"``, ``consistency``,
  ``explain_away``, ``support`` / ``useful``) but measured no better on COIL-100 (see
  ``bench/results/semantics.md``, ``curiosa bench semantics``), and so is setting aside
  a word heard on at most two observations whose meaning overlaps that of a word heard
  at least twice as often, the search then run again without it (``set_aside``,
  ``set_aside_``; on by default in sessions 10-12, off since the EM refinement).

Warm / cool / neutral (issue 5, measured with scratch scripts, 5 x 5-fold CV, not part
of the bench): a word covering several colour regions is one diagonal Gaussian, and the
GA settles on one region per word (a "warm" made of yellows only, which names red
because red is farther from the other words). With a hand-made belief (every feature to
the temperature of the nearest colour prototype) the same classifier reaches 65 %, a
full-covariance Gaussian 69 %, a mixture per word (hard sub-clusters, BIC) 75 %, and the
hand-made *colour* belief with its words mapped to temperature 78 %. With the GA, a full
covariance (``covariance="full"``) gains about 4 points over 5 GA seeds (65 against
61 %) but loses about 2 on colour words; a mixture in the fitness is worse (53 %), and
neither a mixture refitted on the GA's belief completed with every feature whose best
word was said with it (61-64 %), an ensemble of 3 GA seeds (64 %) nor thresholds shrunk
towards one pooled over words (64 %) helps (GA seed 0 unless stated). About 30 of the
190 CV descriptions cannot be right with these tags and features (a tagged colour no
segment shows: obj58, obj67 red, obj79 black; obj90 "red white" and obj93 "red" with the
same neutral share; untagged red print on obj72).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from ..evolution import GAConfig, Generation, evolve
from .beliefs import BeliefProblem
from .classifier import (
    GaussianWords,
    KernelWords,
    check_components,
    classifier_from_dict,
    mixture_words,
)
from .core import (
    Belief,
    Corpus,
    Observation,
    ObservationError,
    WordError,
    check_features,
    check_words,
    detect_ambiguity,
    view_weights,
)

__all__ = ["WordLearner", "Question", "LEARNER_CONFIGS"]

FORMAT = "curiosa.WordLearner/1"

LEARNER_CONFIGS: dict[str, dict] = {
    "thesis": dict(
        proximity=None,
        seed_weighted=False,
        reject=None,
        min_share=0.0,
        var_floor=16.0,
        singletons=False,
        learn_thresholds=False,
        shared_pool=True,
        classifier="gaussian",
        bandwidth=6.0,
        views="pool",
        score="train",
        consistency=0.0,
        explain_away=False,
        log_margin=False,
        support=0,
        useful=0.0,
        covariance="diag",
        set_aside=0,
        aside_overlap=3.0,
        refine=None,
        shrink=0.2,
        components=1,
    ),
    "default": dict(
        proximity=20.0,
        seed_weighted=True,
        reject=None,
        min_share=0.01,
        var_floor=16.0,
        singletons=True,
        learn_thresholds=True,
        shared_pool=False,
        classifier="gaussian",
        bandwidth=6.0,
        views="pool",
        score="held_out",
        consistency=0.0,
        explain_away=False,
        log_margin=True,
        support=0,
        useful=0.0,
        covariance="diag",
        set_aside=0,
        aside_overlap=3.0,
        refine="em",
        shrink=0.2,
        components=1,
    ),
}

# At most this many E-M rounds refine the word models (refine="em"); on COIL-100 they
# settle in 5-40 and 5 already give the same accuracy.
EM_ITERS = 40

# A rare word is set aside when its meaning overlaps that of a word heard at least this
# many times as often (``set_aside``): the common word's meaning is the better supported.
ASIDE_SUPPORT_RATIO = 2.0


@dataclass(frozen=True)
class Question:
    """Something the learner wants to ask the tutor, and why.

    Attributes
    ----------
    kind : {"ambiguous", "set_aside", "uncertain", "unused"}
        ``ambiguous``: Algorithm 4 could not tell these words apart; ``set_aside``: a
        rare word whose meaning looked like another word's (``words`` = the two); the
        learner waits for more examples (``WordLearner(set_aside=...)``);
        ``uncertain``: a feature of a past observation is classified with a low
        posterior; ``unused``: a word the best belief never says where the tutor did.
    words : tuple of str
    text : str
        The sentence to say.
    observation : int or None
        Index of the observation concerned (for ``uncertain``).
    score : float
        Urgency in [0, 1] (questions are sorted by it, highest first).
    """

    kind: str
    words: tuple[str, ...]
    text: str
    observation: int | None = None
    score: float = 1.0


def _quote_list(words: Sequence[str]) -> str:
    q = [f"'{w}'" for w in words]
    if len(q) == 1:
        return q[0]
    return ", ".join(q[:-1]) + " and " + q[-1]


class WordLearner:
    """Learns word meanings by evolving beliefs (thesis §4.3).

    Parameters
    ----------
    config : {"default", "thesis"}
        Base parameter set; any parameter given explicitly overrides it.
    population, generations, elite, crossover_rate, mutation_rate, saturation, patience
        Genetic algorithm (see :class:`curiosa.evolution.GAConfig`).
    proximity : float or None
        Scale of the proximity rule in feature units (None = largest feature distance).
    seed_weighted : bool
        Area-weighted seeds of interpretations (default config).
    reject : float or None
        Reject quantile of the classifier (None = never reject).
    min_share : float
        Share of an observation's area a word must cover to be said.
    var_floor : float
        Smallest per-dimension variance of a word's Gaussian.
    singletons : bool
        Algorithm 4 extension: a one-word utterance set disambiguates its word.
    learn_thresholds : bool
        Learn per word the area share above which it is said (default config).
    classifier : {"gaussian", "kernel"}
        Fitness classifier: Gaussian naive Bayes (thesis) or a kernel density per word
        (:class:`~.classifier.KernelWords`).
    bandwidth : float
        Kernel width of the ``"kernel"`` classifier (feature units).
    shared_pool : bool
        Algorithm 5 as printed: a feature looked at by one word and rejected is lost to
        every word (thesis); False keeps one pool per word (default).
    views : {"pool", "majority", "learned"}
        How a subject seen in several views (per-view weights ``(n, g)``) is described:
        all views pooled (both configs), each view described and the words of at least
        half of the views said, or that fraction learned per word
        (:class:`~.classifier.GaussianWords`). Per view measured worse on COIL-100 than
        pooling (``bench/results/semantics.md``): a colour seen in a few views only (the
        apple on one side of a mug) is still named by the tutor.
    score : {"train", "held_out"}
        How the GA scores a belief (:class:`~.beliefs.BeliefProblem`): describing the
        observations with the classifier fitted on them (thesis), or each with the
        classifier fitted without its own features (default; 5 x 5-fold CV on the 38
        COIL objects, with ``log_margin``: colour 57 -> 60-64 % over GA seeds 0-2).
    consistency : float
        Weight in [0, 1) of the fitness term rewarding features classified as words
        said with them (0 in both configs; 0.1-0.5 measured 50-55 % colour exact,
        2 x 5-fold CV, against 57-59 % without).
    explain_away : bool
        Description by elimination (:meth:`~.classifier.GaussianWords.explain_away_said`);
        off in both configs (with the default scoring 55.3 % against 60.0 %, 5 x 5-fold).
    log_margin : bool
        Learned share thresholds at the geometric mean of the widest gap (default
        config): held-out shares of a secondary colour are small (2-15 %), and the
        arithmetic midpoint of 2 % and 30 % would miss most of them.
    support : int
        A word must be said rightly (held-out descriptions of the training observations)
        on at least this many observations to name anything (0 in both configs).
    useful : float
        ... and at least this share of the area it wins on them must lie in descriptions
        that rightly say it (0 in both configs). A word failing either is *mute*
        (:class:`~.beliefs.BeliefProblem`): never predicted, so a word tagged on one or
        two objects with a junk meaning ("black" made of obj79's yellow) does not steal
        the features of the right word on new objects, and the learner asks for more
        examples of it (not with ``explain_away``, which hands failing words' features
        on itself). Measured no better: ``support=1, useful=0.5``, colour 5 x 5-fold CV
        on the 38 COIL objects, GA seeds 0 / 3 / 4: 61.1 / 61.1 / 58.9 % against
        60.0 / 61.1 / 59.5 % without; warm / cool / neutral 62.6 % against 64.7 %.
    covariance : {"diag", "full"}
        Covariance of each word's Gaussian (:class:`~.classifier.GaussianWords`):
        diagonal (Gaussian naive Bayes, both configs) or full, eigenvalues floored at
        ``var_floor``; only with ``classifier="gaussian"``. Full lets a word spanning
        several colour regions along a line ("cool": greens and blues) be one elongated
        ellipse. 5 x 5-fold CV on the 38 COIL objects (measured outside the bench), GA
        seeds 0-4: warm / cool / neutral 64.2 / 63.2 / 66.3 / 65.3 / 67.4 % (mean 65.3)
        against 64.7 / 58.4 / 61.1 / 61.6 / 61.1 % (61.4) diagonal; but colour words,
        seeds 0-2, 61.6 / 56.3 / 62.1 % against 60.0 / 62.1 / 63.7 %, and a fit about
        2.5 times slower; hence off in both configs.
    set_aside : int
        Words heard on at most this many observations whose meaning overlaps that of a
        word heard at least twice as often (Bhattacharyya distance of their Gaussians
        below ``aside_overlap``) are *set aside*: the search is run again without them,
        so their features go to the words that explain them elsewhere, they are never
        said, and :meth:`questions` asks for more examples (``set_aside_``). Off (0) in
        both configs since the EM refinement (``refine``), which does its job: a junk
        "black" no longer steals yellow (tested), and with the refinement setting words
        aside lowers the learning curve (``bench/results/semantics.md``). It was 2 in the
        default config before (sessions 10-12). Why it was made: "black" and "gray" each tag two
        COIL objects whose black or grey no segment shows, so they take a piece of the
        colour said with them (obj79's yellow, obj29's golden metal) and then steal it
        on new objects. 5 x 5-fold CV on the 38 COIL objects: see
        ``bench/results/semantics.md``. A rare word with a meaning of its own, far from
        the others, is kept.
    aside_overlap : float
        Bhattacharyya distance under which two words' meanings overlap (3.0).
    refine : {None, "em"}
        What follows the search. None (thesis): the classifier fitted on the best
        belief describes. ``"em"`` (default): the word models are refined by
        expectation-maximisation over *every* feature of the tagged observations, each
        shared among the words said with it, starting from the best belief
        (:meth:`~.classifier.GaussianWords.fit_em`); the refined words are full-covariance
        Gaussians with priors by weight and the ``shrink`` ridge, and the share
        thresholds are learned again from their descriptions. Why: the belief leaves
        out the features it does not assign and its Gaussians are narrow, fitted to the
        few features of one object; the refined words use every feature and are broad.
        ``bench/results/semantics.md`` has the figures (colour and warm / cool / neutral
        cross-validation, learning curve) and the ablation (diagonal covariance, equal
        priors, no ridge, a uniform start without the GA). It needs the Gaussian
        classifier and the plain description rule: choosing ``classifier="kernel"``,
        ``explain_away``, ``support`` or ``useful`` turns the config's refinement off
        (asking for ``refine="em"`` with them is an error).
    shrink : float
        Ridge of the refined word models, as a fraction of the mean variance of all the
        features (so it does not depend on the feature units): 0.2, about 100 ΔE² for
        the COIL colour features.
    components : int or "bic"
        Gaussians per refined word (``refine="em"``; :func:`~.classifier.mixture_words`):
        1 (both configs), an integer, or ``"bic"``: 1 to 3 per word, chosen by the
        Bayesian information criterion on the features the word wins. A word whose
        examples form separate clusters ("warm": reds and yellows; "cool": greens and
        blues) is then several Gaussians. On COIL-100 it did not help (BIC: colour words
        66.8 -> 65.8 % and 67.1 -> 63.2 % on two cross-validation splits, warm / cool /
        neutral 67.4 -> 70.5 % and 73.4 -> 69.7 %; ``bench/results/semantics.md``).
    uncertain : float
        Posterior below which a feature is "uncertain" (robot-to-human questions, §4.4).
    seed : int
        Seed of every random choice; same seed and data give the same result.

    Examples
    --------
    >>> wl = WordLearner(generations=10, seed=0)
    >>> _ = wl.observe([[80, 0, 0], [20, 0, 0]], ["white", "black"])
    >>> _ = wl.observe([[80, 1, 1]], ["white"])
    >>> _ = wl.fit()
    >>> [w for w, _ in wl.describe([[82, 0, 0]])]
    ['white']
    """

    def __init__(
        self,
        config: str = "default",
        *,
        population: int = 30,
        generations: int = 40,
        elite: int = 1,
        crossover_rate: float = 0.8,
        mutation_rate: float = 0.3,
        saturation: float = 0.5,
        patience: int | None = 12,
        proximity: float | None | str = "config",
        seed_weighted: bool | None = None,
        reject: float | None | str = "config",
        min_share: float | None = None,
        var_floor: float | None = None,
        singletons: bool | None = None,
        learn_thresholds: bool | None = None,
        shared_pool: bool | None = None,
        classifier: str | None = None,
        bandwidth: float | None = None,
        views: str | None = None,
        score: str | None = None,
        consistency: float | None = None,
        explain_away: bool | None = None,
        log_margin: bool | None = None,
        support: int | None = None,
        useful: float | None = None,
        covariance: str | None = None,
        set_aside: int | None = None,
        aside_overlap: float | None = None,
        refine: str | None = "config",
        shrink: float | None = None,
        components: int | str | None = None,
        uncertain: float = 0.6,
        seed: int = 0,
    ) -> None:
        self.config = config
        self.population = population
        self.generations = generations
        self.elite = elite
        self.crossover_rate = crossover_rate
        self.mutation_rate = mutation_rate
        self.saturation = saturation
        self.patience = patience
        self.proximity = proximity
        self.seed_weighted = seed_weighted
        self.reject = reject
        self.min_share = min_share
        self.var_floor = var_floor
        self.singletons = singletons
        self.learn_thresholds = learn_thresholds
        self.shared_pool = shared_pool
        self.classifier = classifier
        self.bandwidth = bandwidth
        self.views = views
        self.score = score
        self.consistency = consistency
        self.explain_away = explain_away
        self.log_margin = log_margin
        self.support = support
        self.useful = useful
        self.covariance = covariance
        self.set_aside = set_aside
        self.aside_overlap = aside_overlap
        self.refine = refine
        self.shrink = shrink
        self.components = components
        self.uncertain = uncertain
        self.seed = seed
        self.observations_: list[Observation] = []

    # ------------------------------------------------------------------ parameters
    def get_params(self) -> dict:
        keys = [
            "config", "population", "generations", "elite", "crossover_rate",
            "mutation_rate", "saturation", "patience", "proximity", "seed_weighted",
            "reject", "min_share", "var_floor", "singletons", "learn_thresholds", "shared_pool",
            "classifier", "bandwidth", "views", "score", "consistency", "explain_away",
            "log_margin", "support", "useful", "covariance", "set_aside", "aside_overlap",
            "refine", "shrink", "components", "uncertain", "seed",
        ]
        return {k: getattr(self, k) for k in keys}

    def _resolved(self) -> dict:
        if self.config not in LEARNER_CONFIGS:
            raise ParameterError(
                f"unknown learner config {self.config!r}; choose from {sorted(LEARNER_CONFIGS)}"
            )
        p = dict(LEARNER_CONFIGS[self.config])
        for k in (
            "seed_weighted", "min_share", "var_floor", "singletons", "learn_thresholds",
            "shared_pool", "classifier", "bandwidth", "views", "score",
            "consistency", "explain_away", "log_margin", "support", "useful", "covariance",
            "set_aside", "aside_overlap", "shrink", "components",
        ):
            if getattr(self, k) is not None:
                p[k] = getattr(self, k)
        for k in ("proximity", "reject", "refine"):
            if getattr(self, k) != "config":
                p[k] = getattr(self, k)
        if p["reject"] is not None and not 0.0 < p["reject"] < 1.0:
            raise ParameterError(f"reject must be in (0, 1) or None, got {p['reject']!r}")
        if not 0.0 <= p["min_share"] < 1.0:
            raise ParameterError(f"min_share must be in [0, 1), got {p['min_share']!r}")
        if p["views"] not in ("pool", "majority", "learned"):
            raise ParameterError(
                f"views must be 'pool', 'majority' or 'learned', got {p['views']!r}"
            )
        if p["score"] not in ("train", "held_out"):
            raise ParameterError(f"score must be 'train' or 'held_out', got {p['score']!r}")
        if p["explain_away"] and p["views"] != "pool":
            raise ParameterError("explain_away needs views='pool'")
        if not 0.0 <= p["consistency"] < 1.0:
            raise ParameterError(f"consistency must be in [0, 1), got {p['consistency']!r}")
        sup = p["support"]
        if isinstance(sup, bool) or not isinstance(sup, (int, np.integer)) or sup < 0:
            raise ParameterError(f"support must be an integer >= 0, got {p['support']!r}")
        if not 0.0 <= p["useful"] <= 1.0:
            raise ParameterError(f"useful must be in [0, 1], got {p['useful']!r}")
        if p["covariance"] not in ("diag", "full"):
            raise ParameterError(
                f"covariance must be 'diag' or 'full', got {p['covariance']!r}"
            )
        if p["covariance"] == "full" and p["classifier"] != "gaussian":
            raise ParameterError("covariance='full' needs classifier='gaussian'")
        sa = p["set_aside"]
        if isinstance(sa, bool) or not isinstance(sa, (int, np.integer)) or sa < 0:
            raise ParameterError(f"set_aside must be an integer >= 0, got {sa!r}")
        if not p["aside_overlap"] > 0:
            raise ParameterError(f"aside_overlap must be > 0, got {p['aside_overlap']!r}")
        if p["refine"] not in (None, "em"):
            raise ParameterError(f"refine must be None or 'em', got {p['refine']!r}")
        if p["refine"] == "em":
            clash = [k for k, off in (("classifier", p["classifier"] == "gaussian"),
                                      ("explain_away", not p["explain_away"]),
                                      ("support", not p["support"]),
                                      ("useful", not p["useful"])) if not off]
            if clash and self.refine == "config":
                # the config's refinement gives way to an option chosen explicitly
                p["refine"] = None
            elif clash:
                raise ParameterError(
                    f"refine='em' works with the Gaussian classifier and its plain "
                    f"description rule; set refine=None to use {', '.join(clash)}")
        sh = p["shrink"]
        if isinstance(sh, bool) or not isinstance(sh, (int, float)) or not sh >= 0:
            raise ParameterError(f"shrink must be a number >= 0, got {sh!r}")
        check_components(p["components"])
        if p["components"] != 1 and p["refine"] != "em":
            raise ParameterError("components other than 1 need refine='em' (the "
                                 "components are fitted by the EM refinement)")
        if p["proximity"] is not None and p["proximity"] <= 0:
            raise ParameterError(f"proximity must be > 0 or None, got {p['proximity']!r}")
        return p

    def _ga_config(self) -> GAConfig:
        return GAConfig(
            population=self.population,
            generations=self.generations,
            elite=self.elite,
            crossover_rate=self.crossover_rate,
            mutation_rate=self.mutation_rate,
            saturation=self.saturation,
            patience=self.patience,
            target=1.0,
        )

    # ------------------------------------------------------------------ data
    @property
    def dim_(self) -> int | None:
        return self.observations_[0].features.shape[1] if self.observations_ else None

    @property
    def heard_(self) -> list[str]:
        """Every word the tutor ever said, sorted."""
        return sorted({u for o in self.observations_ for u in o.utterances})

    def observe(self, features, utterances: Iterable[str], weights=None) -> WordLearner:
        """Record an observation: ``features`` (n, d) seen while the tutor said
        ``utterances``. Nothing is learned until :meth:`fit`.

        Parameters
        ----------
        features : (n, d) array-like
            One row per feature (e.g. CIELAB mean of a segment).
        utterances : iterable of str
            The words said (non-empty, each a non-empty string).
        weights : (n,) or (n, g) array-like, optional
            Area (or any importance) of each feature, overall or in each of g views of
            the subject; default 1 each.

        Raises
        ------
        ObservationError, WordError
            Malformed input; the learner is left unchanged.
        """
        x, w = check_features(features, weights, self.dim_)
        words = check_words(utterances)
        self.observations_.append(Observation(x, words, w))
        return self

    # ------------------------------------------------------------------ learning
    def fit(self, callback: Callable[[Generation], bool | None] | None = None) -> WordLearner:
        """Search the belief that best explains every observation (Eq. 24).

        Runs Algorithm 4 (ambiguity), then the GA of §4.3.3 seeded with ``seed``; a
        previous best belief, when there is one, joins the first generation (warm start).
        """
        p = self._resolved()
        if not self.observations_:
            raise ObservationError("no observation to learn from: call observe() first")
        t0 = time.perf_counter()
        prev = getattr(self, "assignment_", None)
        prev_words = getattr(self, "words_", None) if prev is not None else None
        corpus, problem, best, fitness, res = self._search(p, None, prev, prev_words, callback)
        aside = self._words_to_set_aside(p, corpus, best) if p["set_aside"] else {}
        if aside:
            # search again without them, from the first belief: their features go to
            # the words that explain them elsewhere ("black" made of obj79's yellow
            # becomes yellow's), and nothing learned is lost (the observations keep
            # every word; the next fit decides afresh)
            vocab = [w for w in corpus.words if w not in aside]
            corpus, problem, best, fitness, res2 = self._search(
                p, vocab, best, list(corpus.words), callback)
            res2.evaluations += res.evaluations
            res = res2
        if p["refine"] == "em":
            said, fitted = self._refine_em(p, corpus, best, self.seed)
        else:
            said, fitted = problem.describe_all(best)
        self.words_ = list(corpus.words)
        self.set_aside_ = aside
        self.assignment_ = best
        self.belief_ = Belief.from_assignment(best, self.words_)
        self.classifier_ = fitted
        self.fitness_ = float(fitness)
        self.history_ = res.history_dicts()
        self.evaluations_ = int(res.evaluations)
        self.disambiguated_, self.ambiguous_ = detect_ambiguity(
            [o.utterances for o in self.observations_], singletons=p["singletons"]
        )
        self.train_said_ = said
        self.n_fit_observations_ = len(self.observations_)
        self.fit_seconds_ = time.perf_counter() - t0
        return self

    def _search(self, p: dict, vocab, prev, prev_words, callback):
        """One GA search over the observations, the vocabulary restricted to ``vocab``
        (None: every word heard), warm-started from ``prev`` (a belief over
        ``prev_words``) when given."""
        corpus = Corpus(self.observations_, vocab)
        clf_kw = dict(reject=p["reject"], min_share=p["min_share"], var_floor=p["var_floor"],
                      learn_thresholds=p["learn_thresholds"], views=p["views"],
                      explain_away=p["explain_away"], log_margin=p["log_margin"])
        if p["classifier"] == "kernel":
            clf = KernelWords(**clf_kw, bandwidth=p["bandwidth"])
        else:
            clf = GaussianWords(**clf_kw, covariance=p["covariance"])
        problem = BeliefProblem(
            corpus, clf, p["proximity"], p["seed_weighted"], shared_pool=p["shared_pool"],
            score=p["score"], consistency=p["consistency"], support=int(p["support"]),
            useful=float(p["useful"]),
        )
        initial = []
        if prev is not None and prev_words is not None:
            initial.append(self._carry_over(prev, prev_words, corpus, problem))
        rng = np.random.default_rng(self.seed)
        res = evolve(problem, self._ga_config(), seed=rng, initial=initial, callback=callback)
        return corpus, problem, res.best, res.best_fitness, res

    @staticmethod
    def _words_to_set_aside(p: dict, corpus: Corpus, best: np.ndarray) -> dict[str, str]:
        """Words heard on at most ``set_aside`` observations whose meaning (the Gaussian
        of their interpretation) lies within ``aside_overlap`` (Bhattacharyya distance)
        of a word heard at least twice as often: {word: the word it overlaps}.

        Why: a word tagged on one or two objects whose colour no segment shows takes a
        piece of the other colour said with it ("black" = obj79's dark yellow), then
        steals that colour on every new object; a meaning of its own, far from the
        others, is kept however rare.
        """
        support = corpus.U.sum(axis=0)
        # the diagonal Gaussian of each word's interpretation (unweighted, as meaning())
        g = GaussianWords(var_floor=p["var_floor"]).fit(corpus.X, best, corpus.n_words)
        m, var, has = g.means_, g.vars_, g.present_
        v = (var[:, None] + var[None]) / 2.0  # Bhattacharyya distance of every pair
        dist = 0.125 * np.sum((m[:, None] - m[None]) ** 2 / v, axis=2) + 0.5 * np.sum(
            np.log(v / np.sqrt(var[:, None] * var[None])), axis=2)
        out: dict[str, str] = {}
        for k, w in enumerate(corpus.words):
            if not has[k] or support[k] > p["set_aside"]:
                continue
            near = has & (support >= ASIDE_SUPPORT_RATIO * support[k]) & (
                dist[k] < p["aside_overlap"])
            near[k] = False
            if near.any():
                j = np.flatnonzero(near)
                out[w] = corpus.words[int(j[np.argmin(dist[k, j])])]
        return out

    @staticmethod
    def _refine_em(p: dict, corpus: Corpus, best: np.ndarray, seed: int = 0):
        """The word models refined by EM from the belief ``best`` (``refine="em"``): the
        classifier and the words it says about every observation (Q, K)."""
        clf = mixture_words(
            corpus.X, corpus.allowed, corpus.w, labels=best, shrink=p["shrink"],
            iters=EM_ITERS, components=p["components"], seed=seed,
            var_floor=p["var_floor"], reject=p["reject"],
            min_share=p["min_share"], learn_thresholds=p["learn_thresholds"],
            views=p["views"], log_margin=p["log_margin"],
        )
        lab, _ = clf.predict(corpus.X)
        q_n = len(corpus.observations)
        sh = clf.describe_shares(lab, corpus.wv, corpus.obs, q_n)
        if clf.learn_thresholds:
            clf.fit_thresholds(sh[corpus.tagged], corpus.U[corpus.tagged])
        return clf.said(sh), clf

    @staticmethod
    def _carry_over(prev, prev_words, corpus: Corpus, problem: BeliefProblem) -> np.ndarray:
        index = {w: k for k, w in enumerate(corpus.words)}
        remap = np.array([index.get(w, -1) for w in prev_words] + [-1], dtype=np.int64)
        a = np.full(corpus.n_features, -1, dtype=np.int64)
        n = min(len(prev), corpus.n_features)
        a[:n] = remap[np.asarray(prev[:n])]
        held = np.flatnonzero(a >= 0)
        a[held[~corpus.allowed[held, a[held]]]] = -1  # only words said with the feature
        return problem.repair(a, np.random.default_rng(0))

    def _check_fitted(self) -> None:
        if getattr(self, "classifier_", None) is None:
            raise ObservationError("this WordLearner is not fitted yet: call fit() first")

    # ------------------------------------------------------------------ use
    def describe(self, features, weights=None) -> list[tuple[str, float]]:
        """Words for a new subject, with confidences, most confident first.

        Each feature is classified; a word is said when the features it wins cover at
        least its share of the weight (``min_share`` or the learned threshold; per view
        with ``views`` other than ``"pool"``, ``weights`` being ``(n, g)``). Its
        confidence is the weight-averaged posterior of those features times the share
        they cover, in [0, 1].
        """
        self._check_fitted()
        x, w = check_features(features, weights, self.dim_)
        clf = self.classifier_
        lab, post = clf.predict(x)
        wv = view_weights(w)
        wv = wv / wv.sum()
        obs = np.zeros(len(x), dtype=np.int64)
        w = wv.sum(axis=1)
        if getattr(clf, "explain_away", False):
            said, lab = clf.explain_away_said(clf._scores(x)[0], lab, w, obs, 1)
            said = said[0]
        else:
            said = clf.said(clf.describe_shares(lab, wv, obs, 1))[0]
        sh = self.classifier_.shares(lab, w, obs, 1)[0]
        out = []
        for k in np.flatnonzero(said):
            m = lab == k
            conf = float(np.sum(post[m] * w[m]) / max(np.sum(w[m]), 1e-300))
            out.append((self.words_[k], round(conf * float(min(1.0, sh[k] / 0.5)), 4)))
        out.sort(key=lambda t: (-t[1], t[0]))
        return out

    def classify(self, features) -> list[tuple[str | None, float]]:
        """(word or None when rejected, posterior) for each feature."""
        self._check_fitted()
        x, _ = check_features(features, None, self.dim_)
        lab, post = self.classifier_.predict(x)
        return [
            (self.words_[k] if k >= 0 else None, float(p))
            for k, p in zip(lab, post, strict=True)
        ]

    def meaning(self, word: str) -> dict:
        """What the learner believes ``word`` means: mean, standard deviation and the
        number of features of its interpretation.

        Raises
        ------
        WordError
            If the word was never heard (or is not a string).
        """
        self._check_fitted()
        w = self._known(word)
        if w in self.set_aside_:
            raise WordError(f"{w!r} has no meaning yet: it was heard too rarely, and what "
                            f"was seen with it looks like {self.set_aside_[w]!r} "
                            "(questions() asks for more examples)")
        if w not in self.words_:
            raise WordError(f"{w!r} was heard after the last fit: call fit() to learn it")
        k = self.words_.index(w)
        return {
            "word": w,
            "mean": self.classifier_.means_[k].tolist(),
            "std": np.sqrt(self.classifier_.vars_[k]).tolist(),
            "n_features": len(self.belief_[w].features),
        }

    def _known(self, word: object) -> str:
        (w,) = check_words([word])
        known = self.heard_
        if w not in known:
            raise WordError(
                f"unknown word {w!r}: the tutor never said it (known: {', '.join(known)})"
            )
        return w

    def questions(self, max_uncertain: int = 3) -> list[Question]:
        """What the learner would ask the tutor, most urgent first (§4.3.2, §4.4).

        - words Algorithm 4 cannot disambiguate, grouped with the words they always
          co-occur with: "I cannot tell what is 'round' and what 'rectangular'. Please
          show me other round objects.";
        - rare words set aside because what was seen with them looks like another word
          (``set_aside``): "I have not understood what 'black' means: what I saw with it
          looks 'yellow'. Please show me more black objects.";
        - words the tutor used but the best belief never says (nothing learned for them);
        - past observations whose largest features are classified with a posterior below
          ``uncertain`` ("I am unsure about observation 4: is it 'white' or 'gray'?").
        """
        self._check_fitted()
        qs: list[Question] = []
        amb = sorted(self.ambiguous_)
        done: set[str] = set()
        for w in amb:
            if w in done:
                continue
            group = sorted(
                {
                    u
                    for o in self.observations_
                    if w in o.utterances
                    for u in o.utterances
                    if u in self.ambiguous_
                }
            )
            done |= set(group)
            if len(group) > 1:
                head = "I cannot tell what is " + " and what ".join(f"'{g}'" for g in group)
                text = f"{head}. Please show me other {group[0]} objects."
            else:
                text = f"I am not sure what '{w}' means. Please show me other {w} objects."
            qs.append(Question("ambiguous", tuple(group), text, None, 1.0))
        for w, like in sorted(self.set_aside_.items()):
            if w not in done:
                qs.append(Question(
                    "set_aside", (w, like),
                    f"I have not understood what '{w}' means: what I saw with it looks "
                    f"'{like}'. Please show me more {w} objects.", None, 0.95))
        said_any = self.train_said_.any(axis=0)
        for k, w in enumerate(self.words_):
            if not said_any[k] and w not in done:
                qs.append(
                    Question(
                        "unused",
                        (w,),
                        f"I have not understood what '{w}' means. "
                        f"Please show me more {w} objects.",
                        None,
                        0.9,
                    )
                )
        unc = []
        for q, o in enumerate(self.observations_):
            lab, post = self.classifier_.predict(o.features)
            w = view_weights(o.weights).sum(axis=1)
            w = w / w.sum()
            big = w >= 0.1
            if not big.any():
                continue
            i = int(np.flatnonzero(big)[np.argmin(post[big])])
            if post[i] < self.uncertain:
                ll, _ = self.classifier_._scores(o.features[i : i + 1])
                top2 = np.argsort(-ll[0])[:2]
                cands = tuple(self.words_[k] for k in top2 if np.isfinite(ll[0, k]))
                text = (
                    f"I am unsure about a part of observation {q}: is it "
                    + " or ".join(f"'{c}'" for c in cands)
                    + "?"
                )
                unc.append(Question("uncertain", cands, text, q, float(1.0 - post[i]) * 0.8))
        unc.sort(key=lambda x: -x.score)
        qs.extend(unc[:max_uncertain])
        qs.sort(key=lambda x: -x.score)
        return qs

    def correct(self, features, words: Iterable[str], weights=None, refit: bool = True):
        """The tutor corrects a description (§4.4): ``words`` are the right words for
        ``features``. Becomes a new observation; the search is run again from the
        current best belief.

        Raises
        ------
        WordError
            A word the learner has never heard (teach new words with :meth:`observe`),
            or malformed words. ObservationError for malformed features. In every case
            nothing learned changes.
        """
        self._check_fitted()
        x, w = check_features(features, weights, self.dim_)
        ws = check_words(words)
        for u in ws:
            self._known(u)
        self.observations_.append(Observation(x, ws, w))
        if refit:
            try:
                self.fit()
            except Exception:
                self.observations_.pop()
                raise
        return self

    # ------------------------------------------------------------------ persistence
    def to_dict(self) -> dict:
        d = {
            "format": FORMAT,
            "params": self.get_params(),
            "observations": [o.to_dict() for o in self.observations_],
        }
        if getattr(self, "classifier_", None) is not None:
            d["state"] = {
                "words": self.words_,
                "set_aside": self.set_aside_,
                "assignment": self.assignment_.tolist(),
                "classifier": self.classifier_.to_dict(),
                "fitness": self.fitness_,
                "history": self.history_,
                "evaluations": self.evaluations_,
                "disambiguated": sorted(self.disambiguated_),
                "ambiguous": sorted(self.ambiguous_),
                "train_said": self.train_said_.astype(int).tolist(),
                "n_fit_observations": self.n_fit_observations_,
                "fit_seconds": self.fit_seconds_,
            }
        return d

    @classmethod
    def from_dict(cls, d: dict) -> WordLearner:
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ObservationError(f"not a saved WordLearner (expected format {FORMAT!r})")
        wl = cls(**d["params"])
        wl.observations_ = [Observation.from_dict(o) for o in d["observations"]]
        st = d.get("state")
        if st:
            wl.words_ = list(st["words"])
            wl.set_aside_ = dict(st.get("set_aside", {}))
            wl.assignment_ = np.array(st["assignment"], dtype=np.int64)
            wl.belief_ = Belief.from_assignment(wl.assignment_, wl.words_)
            wl.classifier_ = classifier_from_dict(st["classifier"])
            wl.fitness_ = float(st["fitness"])
            wl.history_ = st["history"]
            wl.evaluations_ = int(st["evaluations"])
            wl.disambiguated_ = set(st["disambiguated"])
            wl.ambiguous_ = set(st["ambiguous"])
            wl.train_said_ = np.array(st["train_said"], dtype=bool).reshape(
                -1, len(wl.words_)
            )
            wl.n_fit_observations_ = int(st["n_fit_observations"])
            wl.fit_seconds_ = float(st["fit_seconds"])
        return wl

    def to_bytes(self) -> bytes:
        """JSON (UTF-8) of parameters, observations and learned state."""
        return json.dumps(self.to_dict(), separators=(",", ":")).encode("utf-8")

    @classmethod
    def from_bytes(cls, data: bytes) -> WordLearner:
        try:
            d = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ObservationError(f"not a saved WordLearner: {exc}") from None
        return cls.from_dict(d)

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(self.to_bytes())
        return p

    @classmethod
    def load(cls, path: str | Path) -> WordLearner:
        p = Path(path)
        if not p.is_file():
            raise ObservationError(f"no saved WordLearner at {p}")
        return cls.from_bytes(p.read_bytes())

    def __repr__(self) -> str:
        state = f", {len(self.words_)} words" if getattr(self, "words_", None) else ""
        return f"WordLearner(config={self.config!r}, seed={self.seed}{state})"
