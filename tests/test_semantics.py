"""Word-meaning learning (thesis ch. 4): beliefs, Algorithms 4 and 5, GA, WordLearner."""

from __future__ import annotations

import numpy as np
import pytest
from semantics_support import PROTOS, make_object, make_world

from curiosa.errors import CuriosaError, ParameterError
from curiosa.semantics import (
    Belief,
    BeliefProblem,
    Corpus,
    GaussianWords,
    Interpretation,
    Observation,
    ObservationError,
    WordError,
    WordLearner,
    detect_ambiguity,
)
from curiosa.semantics.classifier import KernelWords
from curiosa.semantics.core import check_features

FAST = dict(population=16, generations=15, patience=6)


def _learner(world, **kw):
    wl = WordLearner(**{**FAST, **kw})
    for x, w, words in world:
        wl.observe(x, words, w)
    return wl


@pytest.fixture(scope="module")
def fitted():
    return _learner(make_world(0, 24)).fit()


# ------------------------------------------------------------------ Algorithm 4


def test_ambiguity_round_rectangular():
    d, a = detect_ambiguity([{"round", "rectangular"}, {"round", "rectangular"}])
    assert d == set() and a == {"round", "rectangular"}


def test_ambiguity_intersection_and_symmetric_difference():
    # {red, white} & {red, blue} -> red; then {white} vs {blue} symmetric difference is
    # two words, but {red, white} minus D = {white} with singletons.
    d, a = detect_ambiguity([{"red", "white"}, {"red", "blue"}], singletons=False)
    assert d == {"red"} and a == {"white", "blue"}
    # a Δ b -> D (the spec's correction): {red, white} vs {red} differ by white only
    d, a = detect_ambiguity([{"red", "white"}, {"red", "white", "blue"}], singletons=False)
    assert "blue" in d  # the printed "a ∪ b" would have disambiguated all three words
    assert a == {"red", "white"}
    d, a = detect_ambiguity([{"red", "white"}, {"red", "blue"}], singletons=True)
    assert a == set()


def test_ambiguity_question_sentence():
    wl = WordLearner(**FAST)
    rng = np.random.default_rng(0)
    for _ in range(3):
        x, w = make_object(rng, ["red", "white"])
        wl.observe(x, ["round", "rectangular"], w)
    wl.fit()
    texts = [q.text for q in wl.questions() if q.kind == "ambiguous"]
    assert texts == [
        "I cannot tell what is 'rectangular' and what 'round'. "
        "Please show me other rectangular objects."
    ]


# ------------------------------------------------------------------ beliefs


def test_belief_invariant_checked():
    Belief({"a": Interpretation("a", frozenset({0, 1})), "b": Interpretation("b", frozenset({2}))})
    with pytest.raises(ValueError, match="two interpretations"):
        Belief(
            {"a": Interpretation("a", frozenset({0, 1})), "b": Interpretation("b", frozenset({1}))}
        )
    b = Belief.from_assignment(np.array([0, -1, 1, 0]), ["a", "b"])
    assert b["a"].features == {0, 3} and b["b"].features == {2}
    assert b.to_assignment(4, ["a", "b"]).tolist() == [0, -1, 1, 0]


def _fix(world):
    out = []
    for x, w, words in world:
        fx, fw = check_features(x, w)
        out.append(Observation(fx, tuple(words), fw))
    return out


@pytest.mark.parametrize("thesis", [True, False])
def test_generation_is_coherent(thesis):
    world = make_world(1, 20)
    corpus = Corpus(_fix(world))
    kw = dict(proximity=None) if thesis else dict(proximity=20.0, seed_weighted=True,
                                                  shared_pool=False)
    prob = BeliefProblem(corpus, GaussianWords(), **kw)
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = prob.random_genome(rng)
        Belief.from_assignment(a, corpus.words)  # invariant
        claimed = a >= 0
        # a feature only names a word said when it was observed
        assert np.all(corpus.allowed[np.flatnonzero(claimed), a[claimed]])
        # coherence: each observation keeps a feature in X(u) for every u said there
        for q in range(len(corpus.observations)):
            s, e = corpus.starts[q], corpus.starts[q + 1]
            for k in np.flatnonzero(corpus.U[q]):
                assert np.any(a[s:e] == k)


def test_crossover_and_mutation_keep_invariant_and_coherence():
    corpus = Corpus(_fix(make_world(2, 16)))
    prob = BeliefProblem(corpus, GaussianWords(), proximity=20.0, seed_weighted=True,
                         shared_pool=False)
    rng = np.random.default_rng(1)
    a, b = prob.random_genome(rng), prob.random_genome(rng)
    for child in [*prob.crossover(a, b, rng), prob.mutate(a, rng, 1.0), prob.mutate(b, rng, 3.0)]:
        claimed = child >= 0
        assert np.all(corpus.allowed[np.flatnonzero(claimed), child[claimed]])
        for q in range(len(corpus.observations)):
            s, e = corpus.starts[q], corpus.starts[q + 1]
            for k in np.flatnonzero(corpus.U[q]):
                assert np.any(child[s:e] == k)


def test_true_belief_has_fitness_one():
    world = make_world(3, 18)
    corpus = Corpus(_fix(world))
    # the true belief: a feature belongs to the word whose prototype is nearest, if said
    protos = np.array([PROTOS[w] for w in corpus.words])
    d = np.linalg.norm(corpus.X[:, None] - protos[None], axis=2)
    near = np.argmin(d, axis=1)
    truth = np.where((d.min(axis=1) < 15) & corpus.allowed[np.arange(len(near)), near], near, -1)
    prob = BeliefProblem(corpus, GaussianWords(min_share=0.05, reject=0.999), proximity=20.0)
    assert prob.fitness(truth) == 1.0
    nothing = np.full(corpus.n_features, -1)
    assert prob.fitness(nothing) < 0.5


# ------------------------------------------------------------------ the learner


def test_learner_learns_colour_words(fitted):
    assert fitted.words_ == sorted(PROTOS)
    assert fitted.fitness_ > 0.95
    rng = np.random.default_rng(99)
    ok = 0
    tests = [["red"], ["blue", "white"], ["green", "yellow"], ["white"], ["red", "yellow"]]
    for words in tests * 2:
        x, w = make_object(rng, words)
        ok += sorted(t for t, _ in fitted.describe(x, w)) == words
    assert ok >= 9
    for _word, conf in fitted.describe(*make_object(rng, ["red"])):
        assert 0.0 < conf <= 1.0
    m = fitted.meaning("red")
    assert np.allclose(m["mean"], PROTOS["red"], atol=6)


def test_impertinent_features_do_not_produce_words(fitted):
    # a red object with a small patch of an exact blue: blue must not be said
    x, w = make_object(np.random.default_rng(5), ["red"], impertinent=0)
    x = np.vstack([x, PROTOS["blue"]])
    w = np.append(w, 0.01)
    assert [t for t, _ in fitted.describe(x, w)] == ["red"]


def test_thesis_config_runs(fitted):
    wl = _learner(make_world(0, 12), config="thesis").fit()
    assert wl.fitness_ > 0.3
    assert wl.classifier_.reject is None and wl.classifier_.min_share == 0.0


def test_deterministic_given_seed():
    world = make_world(4, 12)
    a = _learner(world, seed=3).fit()
    b = _learner(world, seed=3).fit()
    assert np.array_equal(a.assignment_, b.assignment_)
    assert a.history_ == b.history_


def test_save_load_roundtrip(fitted, tmp_path):
    p = fitted.save(tmp_path / "w.json")
    wl = WordLearner.load(p)
    x, w = make_object(np.random.default_rng(7), ["green", "white"])
    assert wl.describe(x, w) == fitted.describe(x, w)
    assert wl.words_ == fitted.words_ and wl.fitness_ == fitted.fitness_
    assert WordLearner.from_bytes(fitted.to_bytes()).to_bytes() == fitted.to_bytes()
    assert p.read_bytes()[:1] == b"{"  # JSON, not pickle
    with pytest.raises(ObservationError):
        WordLearner.from_bytes(b"\x80\x04junk")


def _state(wl):
    return wl.to_bytes()


def test_errors_are_clear_and_leave_state_intact(fitted):
    before = _state(fitted)
    x, w = make_object(np.random.default_rng(8), ["red"])
    bad_calls = [
        (lambda: fitted.correct(x, ["purple"], w), WordError, "unknown word 'purple'"),
        (lambda: fitted.meaning("purple"), WordError, "unknown word"),
        (lambda: fitted.correct(x, [], w), WordError, "empty"),
        (lambda: fitted.correct(x, "red", w), WordError, "list of words"),
        (lambda: fitted.correct(x, [3], w), WordError, "must be a string"),
        (lambda: fitted.correct(x[:, :2], ["red"]), ObservationError, "dimension"),
        (lambda: fitted.describe(np.zeros((0, 3))), ObservationError, "non-empty"),
        (lambda: fitted.describe([[np.nan, 0, 0]]), ObservationError, "NaN"),
        (lambda: fitted.observe(x, ["red"], w[:1]), ObservationError, "weight"),
        (lambda: fitted.observe(x, [""]), WordError, "empty word"),
    ]
    for call, exc, msg in bad_calls:
        with pytest.raises(exc, match=msg):
            call()
        assert _state(fitted) == before
    assert issubclass(WordError, CuriosaError) and issubclass(ObservationError, CuriosaError)
    with pytest.raises(ObservationError, match="not fitted"):
        WordLearner().describe([[1, 2, 3]])
    with pytest.raises(ObservationError, match="no observation"):
        WordLearner().fit()


def test_correct_adds_an_observation_and_refits():
    world = make_world(5, 15)
    wl = _learner(world).fit()
    n = len(wl.observations_)
    x, w = make_object(np.random.default_rng(9), ["blue"])
    wl.correct(x, ["blue"], w)
    assert len(wl.observations_) == n + 1 and wl.n_fit_observations_ == n + 1
    assert [t for t, _ in wl.describe(x, w)] == ["blue"]


def test_questions_for_unsure_and_unlearned_words():
    world = make_world(6, 12, vocab=("red", "white", "blue"))
    wl = _learner(world)
    rng = np.random.default_rng(1)
    # "purple" said once together with red: nothing tells the two apart
    x, w = make_object(rng, ["red"])
    wl.observe(x, ["red", "purple"], w)
    wl.fit()
    qs = wl.questions()
    assert qs and all(0 <= q.score <= 1 for q in qs)
    assert any("purple" in q.words for q in qs)
    assert all(isinstance(q.text, str) and q.text.endswith((".", "?")) for q in qs)


def test_kernel_classifier_option_roundtrips():
    wl = _learner(make_world(0, 16), classifier="kernel", bandwidth=5.0).fit()
    x, w = make_object(np.random.default_rng(4), ["green", "white"])
    assert sorted(t for t, _ in wl.describe(x, w)) == ["green", "white"]
    back = WordLearner.from_bytes(wl.to_bytes())
    assert back.describe(x, w) == wl.describe(x, w)


def test_bad_parameters_raise():
    from curiosa.errors import ParameterError

    wl = WordLearner(config="nope")
    wl.observe([[1.0, 2.0, 3.0]], ["red"])
    with pytest.raises(ParameterError, match="config"):
        wl.fit()
    with pytest.raises(ParameterError, match="min_share"):
        WordLearner(min_share=1.5).observe([[1.0, 2.0, 3.0]], ["red"]).fit()


# ------------------------------------------------------------------ default-config scoring


def test_held_out_prediction_matches_refitting_without_the_observation():
    corpus = Corpus(_fix(make_world(5, 10)))
    protos = np.array([PROTOS[w] for w in corpus.words])
    d = np.linalg.norm(corpus.X[:, None] - protos[None], axis=2)
    d[~corpus.allowed] = np.inf
    a = np.where(d.min(axis=1) < 15, d.argmin(axis=1), -1)
    clf = GaussianWords(reject=None, held_out_fallback=False)
    got = clf.predict_held_out(corpus.X, a, corpus.n_words, corpus.w, corpus.obs)
    for q in range(len(corpus.observations)):
        mine = corpus.obs == q
        ref = GaussianWords(reject=None).fit(corpus.X, np.where(mine, -1, a), corpus.n_words,
                                             corpus.w)
        assert np.array_equal(got[mine], ref.predict(corpus.X[mine])[0])
    kern = KernelWords(reject=None, held_out_fallback=False, bandwidth=5.0)
    got = kern.predict_held_out(corpus.X, a, corpus.n_words, corpus.w, corpus.obs)
    for q in range(len(corpus.observations)):
        mine = corpus.obs == q
        ref = KernelWords(reject=None, bandwidth=5.0).fit(
            corpus.X, np.where(mine, -1, a), corpus.n_words, corpus.w)
        assert np.array_equal(got[mine], ref.predict(corpus.X[mine])[0])
    # a word whose only examples are in q: absent there (feature 1 falls to word 0),
    # unless the fallback keeps them
    X = np.array([[0.0, 0, 0], [50.0, 0, 0], [1.0, 0, 0]])
    lab, obs, w = np.array([0, 1, 0]), np.array([0, 0, 1]), np.ones(3)
    assert GaussianWords(held_out_fallback=False, reject=None).predict_held_out(
        X, lab, 2, w, obs).tolist() == [0, 0, 0]
    assert GaussianWords(reject=None).predict_held_out(X, lab, 2, w, obs).tolist() == [0, 1, 0]


def test_log_margin_threshold_is_the_geometric_mean_of_the_gap():
    s = np.array([0.0, 0.02, 0.15, 0.30])
    y = np.array([False, False, True, True])
    t_lin, e_lin = GaussianWords(min_share=0.01)._best_threshold(s, y)
    t_log, e_log = GaussianWords(min_share=0.01, log_margin=True)._best_threshold(s, y)
    assert e_lin == e_log == 0
    assert t_lin == pytest.approx(0.085) and t_log == pytest.approx(np.sqrt(0.02 * 0.15))


def test_explain_away_gives_a_failing_words_features_to_the_next_word():
    clf = GaussianWords(min_share=0.01, explain_away=True)
    clf.thresholds_ = np.array([0.8, 0.2, 0.1])  # word 0 is rarely said
    clf.n_words_ = 3
    # one subject: feature 0 (area 0.6) slightly prefers word 0 over word 1
    ll = np.array([[-1.0, -2.0, -9.0], [-9.0, -1.0, -9.0], [-9.0, -9.0, -1.0]])
    lab = ll.argmax(axis=1)
    w = np.array([0.6, 0.1, 0.3])
    obs = np.zeros(3, dtype=np.int64)
    plain = clf.said(clf.shares(lab, w, obs, 1))[0]
    assert plain.tolist() == [False, False, True]  # word 1 (0.1 < 0.2) is lost
    said, final = clf.explain_away_said(ll, lab, w, obs, 1)
    assert said[0].tolist() == [False, True, True] and final.tolist() == [1, 1, 2]
    # unnamed (rejected) features stay unnamed
    said, final = clf.explain_away_said(ll, np.array([-1, 1, 2]), w, obs, 1)
    assert final[0] == -1 and said[0].tolist() == [False, False, True]
    with pytest.raises(ValueError, match="explain_away"):
        GaussianWords(explain_away=True, views="majority")


def test_default_and_thesis_scoring():
    world = make_world(6, 14)
    th = _learner(world, config="thesis").fit()
    assert not th.classifier_.log_margin and not th.classifier_.explain_away
    corpus = Corpus(_fix(world))
    held = BeliefProblem(corpus, GaussianWords(min_share=0.01, learn_thresholds=True),
                         20.0, score="held_out")
    train = BeliefProblem(corpus, GaussianWords(min_share=0.01, learn_thresholds=True),
                          20.0, score="train")
    rng = np.random.default_rng(0)
    genomes = [held.random_genome(rng) for _ in range(6)]
    fh = [held.fitness(g) for g in genomes]
    ft = [train.fitness(g) for g in genomes]
    assert all(0.0 <= f <= 1.0 for f in fh) and fh != ft  # a different criterion
    cons = BeliefProblem(corpus, GaussianWords(min_share=0.01, learn_thresholds=True), 20.0,
                         consistency=0.5)
    assert [cons.fitness(g) for g in genomes] != ft
    with pytest.raises(ValueError, match="score"):
        BeliefProblem(corpus, GaussianWords(), score="test")
    with pytest.raises(ValueError, match="consistency"):
        BeliefProblem(corpus, GaussianWords(), consistency=1.0)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(score="test"), "score"),
        (dict(consistency=-0.1), "consistency"),
        (dict(explain_away=True, views="majority"), "explain_away"),
        (dict(support=-1), "support"),
        (dict(support=1.5), "support"),
        (dict(useful=1.5), "useful"),
    ],
)
def test_bad_scoring_parameters_raise(kw, match):
    from curiosa.errors import ParameterError

    with pytest.raises(ParameterError, match=match):
        WordLearner(**kw).observe([[1.0, 2.0, 3.0]], ["red"]).fit()


# ------------------------------------------------------------------ mute words (support)


def _black_print_world():
    """obj79 in miniature: "black" is said once, with "yellow", on an object whose only
    colours are yellow (the black print merged into the yellow); yellow and white
    objects besides."""
    rng = np.random.default_rng(3)
    world = [(*make_object(rng, ["yellow"], noise=0.5, impertinent=0), ("black", "yellow"))]
    for words in (["yellow"], ["yellow"], ["white", "yellow"], ["white"], ["white"],
                  ["white", "yellow"], ["yellow"]):
        world.append((*make_object(rng, words, impertinent=0), tuple(words)))
    return world


def _black_belief(corpus):
    """Every feature to yellow or white, except one yellow patch of observation 0 to
    black (a belief the GA can reach: it explains observation 0's "black")."""
    k = {w: i for i, w in enumerate(corpus.words)}
    protos = np.array([PROTOS["yellow"], PROTOS["white"]])
    near = np.linalg.norm(corpus.X[:, None] - protos[None], axis=2).argmin(axis=1)
    a = np.where(near == 0, k["yellow"], k["white"])
    a[0] = k["black"]
    return a, k


def test_a_word_never_said_rightly_is_mute():
    corpus = Corpus(_fix(_black_print_world()))
    a, k = _black_belief(corpus)
    yellow_x = corpus.X[:1] + np.array([[0.0, 0, 0], [1.0, -1, 1]])  # near black's patch

    def problem(**kw):
        clf = GaussianWords(min_share=0.01, reject=None, learn_thresholds=True,
                            log_margin=True)
        return BeliefProblem(corpus, clf, 20.0, score="held_out", **kw)

    # without support, "black" keeps its yellow patch and wins yellow features anew
    said0, clf0 = problem().describe_all(a)
    assert not hasattr(clf0, "muted_")
    assert (clf0.predict(yellow_x)[0] == k["black"]).any()
    # most of the area it wins lies on yellow objects where it is not said: mute, never
    # predicted, its features go to yellow
    said1, clf1 = problem(support=1, useful=0.5).describe_all(a)
    assert clf1.muted_.tolist() == [w == "black" for w in corpus.words]
    assert not said1[:, k["black"]].any()
    assert (clf1.predict(yellow_x)[0] == k["yellow"]).all()
    assert said1[:, k["yellow"]].sum() >= said0[:, k["yellow"]].sum()
    # support alone: said rightly once (on its own object, whose patch it keeps when
    # held out), so support 1 keeps it and support 2 mutes it
    _, clf2 = problem(support=1).describe_all(a)
    assert not clf2.muted_.any()
    _, clf3 = problem(support=2).describe_all(a)
    assert clf3.muted_[k["black"]] and not clf3.muted_[k["yellow"]]
    # the area criterion alone mutes it too
    _, clf4 = problem(useful=0.5).describe_all(a)
    assert clf4.muted_.tolist() == clf1.muted_.tolist()
    # words said rightly and mostly where they win stay
    assert not clf1.muted_[k["white"]] and not clf3.muted_[k["white"]]
    with pytest.raises(ValueError, match="support"):
        problem(support=-1)
    with pytest.raises(ValueError, match="useful"):
        problem(useful=1.5)


def test_mute_words_leave_an_unsupported_word_without_meaning():
    world = _black_print_world()
    wl = _learner(world, seed=0, support=1, useful=0.5, set_aside=0).fit()
    # off in both configs (measured no better on COIL-100)
    for config in ("default", "thesis"):
        p = WordLearner(config)._resolved()
        assert p["support"] == 0 and p["useful"] == 0.0
    assert not hasattr(_learner(world, seed=0).fit().classifier_, "muted_")
    assert wl.get_params()["support"] == 1
    assert wl.classifier_.muted_[wl.words_.index("black")]
    rng = np.random.default_rng(11)
    for _ in range(3):
        x, w = make_object(rng, ["yellow"], impertinent=0)
        assert [t for t, _ in wl.describe(x, w)] == ["yellow"]
    assert any(q.kind == "unused" and q.words == ("black",) for q in wl.questions())
    # the mute word survives saving
    again = WordLearner.from_bytes(wl.to_bytes())
    assert not again.classifier_.present_[wl.words_.index("black")]
    x, w = make_object(rng, ["yellow"], impertinent=0)
    assert again.describe(x, w) == wl.describe(x, w)


def test_the_em_refinement_keeps_a_junk_word_from_stealing_colours():
    """The default learner (EM refinement, nothing set aside) on obj79's "black": without
    the refinement the black made of yellow steals yellow objects; with it they stay
    yellow, and the learner asks for black examples."""
    world = _black_print_world()
    raw = _learner(world, seed=0, refine=None).fit()
    wl = _learner(world, seed=0).fit()
    assert wl.set_aside_ == {} and "black" in wl.words_
    rng = np.random.default_rng(12)
    said_raw, said = [], []
    for _ in range(6):
        x, w = make_object(rng, ["yellow"], impertinent=0)
        said_raw.append([t for t, _ in raw.describe(x, w)])
        said.append([t for t, _ in wl.describe(x, w)])
    assert all(s == ["yellow"] for s in said)
    assert any("black" in s for s in said_raw)  # what the refinement mends
    q = [q for q in wl.questions() if q.kind == "unused"]
    assert [x.words for x in q] == [("black",)]


def test_a_rare_word_that_looks_like_another_is_set_aside():
    """obj79's "black": heard once, its meaning made of yellow, so it is set aside
    (``set_aside=2``), never said, asked about, and kept in the observations; a rare word
    with a colour of its own is kept; the thesis config never sets aside."""
    world = _black_print_world()
    off = _learner(world, seed=0, set_aside=0, refine=None).fit()
    assert off.set_aside_ == {} and "black" in off.words_
    wl = _learner(world, seed=0, set_aside=2).fit()
    assert WordLearner("default")._resolved()["set_aside"] == 0
    assert WordLearner("thesis")._resolved()["set_aside"] == 0
    assert wl.set_aside_ == {"black": "yellow"}
    assert "black" not in wl.words_ and "black" in wl.heard_
    assert any(o.utterances == ("black", "yellow") for o in wl.observations_)
    rng = np.random.default_rng(12)
    for _ in range(3):
        x, w = make_object(rng, ["yellow"], impertinent=0)
        assert [t for t, _ in wl.describe(x, w)] == ["yellow"]
    q = [q for q in wl.questions() if q.kind == "set_aside"]
    assert len(q) == 1 and q[0].words == ("black", "yellow") and "black" in q[0].text
    with pytest.raises(WordError, match="black.*yellow"):
        wl.meaning("black")
    # saved and restored; the tutor may still use the word in a correction
    again = WordLearner.from_bytes(wl.to_bytes())
    assert again.set_aside_ == wl.set_aside_
    x, w = make_object(rng, ["yellow"], impertinent=0)
    assert again.describe(x, w) == wl.describe(x, w)
    again.correct(x, ["black", "yellow"], w, refit=False)
    assert again.observations_[-1].utterances == ("black", "yellow")
    # a rare word with a meaning of its own stays: "blue" once, beside white
    x, w = make_object(np.random.default_rng(5), ["blue", "white"], impertinent=0)
    kept = _learner(world + [(x, w, ("blue", "white"))], seed=0, set_aside=2).fit()
    assert "blue" in kept.words_ and "blue" not in kept.set_aside_
    with pytest.raises(ParameterError, match="set_aside"):
        WordLearner(set_aside=-1).observe([[1.0, 2.0, 3.0]], ["red"]).fit()
    with pytest.raises(ParameterError, match="aside_overlap"):
        WordLearner(aside_overlap=0).observe([[1.0, 2.0, 3.0]], ["red"]).fit()
