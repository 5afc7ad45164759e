"""Several sensors at once (thesis §4.5; proposed there, validated here on generated scenes).

**Soft sensors** turn a :class:`curiosa.Fragment` (``.mask``, ``.bbox``, ``.area``,
``.image``) into a feature vector, each scaled so that two clearly different categories
are some 20 units apart (the default proximity scale of the learner):

- ``colour``: mean CIELAB of the fragment's pixels;
- ``size``: ``15 ln(area / image area)``;
- ``shape``: ``80 x`` fill ratio (area / bounding-box area: disc 0.79, square 1, triangle
  0.5) and ``20 ln(w / h)``;
- ``position``: ``60 x`` the centre's x and y as fractions of the image (egocentric).

**Observations** (Eq. 29): the features of every subject in the scene from every sensor,
and a *set of phrases*, one per subject ("big yellow square", "small red disc"); which
phrase belongs to which subject is not given.

**Sensor beliefs and co-evolution** (Eq. 30): a sensor belief ``B_S`` gives every word a
sensor. Its fitness: for each sensor, a :class:`~.learner.WordLearner` is evolved on that
sensor's features with only the words ``B_S`` gives it; every scene is then described by
all the sensors' learners together and scored with Eq. 26 over all words (``v_q`` summed
over sensors; the thesis's "best average fitness" would let a sensor with no words score
a perfect 1). Tutors qualify subjects partially (§4.5.1), so a word the robot says and the
tutor did not counts as superfluous only when the tutor said another word of the same
sensor in that observation (inner learners see only such observations anyway). Inner
learners use the reject option: a word alone on a sensor must be able to say "none".
The outer GA (:func:`curiosa.evolution.evolve`) evolves ``B_S``: initial
beliefs drawn, word by word, with probability rising with how well the word alone is
explained by each sensor (the analogue of coherent generation), one-point crossover,
mutation moving ``round(strength)`` words to another sensor; inner results are cached by
(sensor, words).
"""

from __future__ import annotations

import math
import time
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..evolution import GAConfig, Problem, evolve
from .core import WordError, check_words
from .learner import WordLearner

__all__ = [
    "SENSORS",
    "colour_sensor",
    "size_sensor",
    "shape_sensor",
    "position_sensor",
    "sense",
    "Scene",
    "make_scene",
    "MultiSensorLearner",
    "bench_sensors",
]


def _pixels(frag) -> np.ndarray:
    if frag.image is None:
        raise ValueError("the fragment has no source image (needed by the colour sensor)")
    return frag.image[frag.mask]


def colour_sensor(frag) -> np.ndarray:
    """Mean CIELAB colour of the fragment's pixels."""
    from .coil import rgb_to_lab

    return rgb_to_lab(_pixels(frag).reshape(-1, 3).mean(axis=0))


def size_sensor(frag) -> np.ndarray:
    """``15 ln(area / image area)``."""
    h, w = frag.mask.shape
    return np.array([15.0 * math.log(max(frag.area, 1) / (h * w))])


def shape_sensor(frag) -> np.ndarray:
    """``80 x`` fill ratio and ``20 ln(w / h)`` of the bounding box."""
    _, _, w, h = frag.bbox
    return np.array([80.0 * frag.area / max(w * h, 1), 20.0 * math.log(max(w, 1) / max(h, 1))])


def position_sensor(frag) -> np.ndarray:
    """``60 x`` the centre of the bounding box, as fractions of the image width, height."""
    x, y, w, h = frag.bbox
    hh, ww = frag.mask.shape
    return np.array([60.0 * (x + w / 2) / ww, 60.0 * (y + h / 2) / hh])


SENSORS: dict[str, Callable] = {
    "colour": colour_sensor,
    "size": size_sensor,
    "shape": shape_sensor,
    "position": position_sensor,
}


def sense(fragments: Sequence, sensors: Mapping[str, Callable] = SENSORS) -> dict[str, np.ndarray]:
    """Features of several fragments from every sensor: ``{sensor: (n, d)}``."""
    return {name: np.array([f(fr) for fr in fragments]) for name, f in sensors.items()}


# ----------------------------------------------------------------------------- scenes

SCENE_WORDS = {
    "colour": {"red": (210, 40, 40), "green": (40, 170, 60), "blue": (40, 70, 210),
               "yellow": (235, 210, 40), "white": (235, 235, 235)},
    "size": {"small": 7.0, "big": 17.0},
    "shape": ("round", "square", "triangle"),
    "position": {"left": (0.08, 0.28), "middle": (0.42, 0.58), "right": (0.72, 0.92)},
}


@dataclass
class Scene:
    """A generated scene: image, the subjects' fragments and their true words."""

    image: np.ndarray
    fragments: list
    truth: list[dict[str, str]] = field(default_factory=list)

    def phrases(self, rng: np.random.Generator | None = None, keep: float = 1.0) -> list[list]:
        """The tutor's phrases, one per subject; with ``keep < 1`` each word is said with
        that probability (at least one per phrase)."""
        out = []
        for t in self.truth:
            words = list(t.values())
            if keep < 1.0 and rng is not None:
                m = rng.random(len(words)) < keep
                if not m.any():
                    m[int(rng.integers(0, len(words)))] = True
                words = [w for w, k in zip(words, m, strict=True) if k]
            out.append(words)
        return out


def make_scene(rng: np.random.Generator, n_subjects: int | None = None,
               height: int = 120, width: int = 160) -> Scene:
    """A dark table with 1–2 (or ``n_subjects``) coloured shapes at distinct positions."""
    from ..extraction import Fragment

    n = int(rng.integers(1, 3)) if n_subjects is None else n_subjects
    img = np.full((height, width, 3), 25, np.uint8)
    img = np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
    yy, xx = np.mgrid[:height, :width]
    places = rng.choice(list(SCENE_WORDS["position"]), size=n, replace=False)
    frags, truth = [], []
    for place in places:
        colour = str(rng.choice(list(SCENE_WORDS["colour"])))
        size = str(rng.choice(list(SCENE_WORDS["size"])))
        shape = str(rng.choice(SCENE_WORDS["shape"]))
        lo, hi = SCENE_WORDS["position"][place]
        r = SCENE_WORDS["size"][size] * rng.uniform(0.85, 1.15)
        cx = rng.uniform(lo, hi) * width
        cy = rng.uniform(0.4, 0.6) * height
        if shape == "round":
            m = (yy - cy) ** 2 + (xx - cx) ** 2 <= r * r
        elif shape == "square":
            s = r * 0.89
            m = (np.abs(yy - cy) <= s) & (np.abs(xx - cx) <= s)
        else:
            top, bot = cy - r, cy + r
            half = (yy - top) / (2 * r) * r * 1.1
            m = (yy >= top) & (yy <= bot) & (np.abs(xx - cx) <= half)
        m &= ~np.any([f.mask for f in frags], axis=0) if frags else True
        base = np.array(SCENE_WORDS["colour"][colour], float) * rng.uniform(0.85, 1.05)
        shade = rng.normal(0, 6, (int(m.sum()), 3))
        img[m] = np.clip(base + shade, 0, 255).astype(np.uint8)
        ys, xs = np.nonzero(m)
        bbox = (int(xs.min()), int(ys.min()), int(np.ptp(xs) + 1), int(np.ptp(ys) + 1))
        frags.append(Fragment(mask=m, bbox=bbox, area=int(m.sum()), mean_saliency=1.0))
        truth.append({"colour": colour, "size": size, "shape": shape, "position": str(place)})
    for f in frags:
        f.image = img
    return Scene(img, frags, truth)


# ----------------------------------------------------------------------------- learner


def _stable_seed(*parts) -> int:
    return zlib.crc32(repr(parts).encode()) & 0x7FFFFFFF


class _SensorBeliefProblem(Problem[np.ndarray]):
    def __init__(self, owner: MultiSensorLearner):
        self.o = owner
        self.S = len(owner.sensor_names_)
        self.K = len(owner.words_)
        self.prior = owner.word_sensor_prior_

    def random_genome(self, rng):
        return np.array([rng.choice(self.S, p=self.prior[k]) for k in range(self.K)])

    def fitness(self, genome):
        return self.o._score(genome)

    def crossover(self, a, b, rng):
        if self.K < 2:
            return a.copy(), b.copy()
        c = int(rng.integers(1, self.K))
        return np.r_[a[:c], b[c:]], np.r_[b[:c], a[c:]]

    def mutate(self, g, rng, strength):
        g = g.copy()
        n = int(min(self.K, max(1, round(strength))))
        for k in rng.choice(self.K, size=n, replace=False):
            p = self.prior[k].copy()
            p[g[k]] = 0.0
            if p.sum() <= 0:
                p = np.ones(self.S)
                p[g[k]] = 0.0
            g[k] = rng.choice(self.S, p=p / p.sum())
        return g

    def key(self, g):
        return g.tobytes()


class MultiSensorLearner:
    """Learns which words belong to which sensor and what they mean (§4.5).

    Parameters
    ----------
    sensors : mapping name -> callable(Fragment) -> (d,) array
    population, generations : int
        Outer GA over sensor beliefs.
    inner : dict
        Parameters of each per-sensor :class:`WordLearner`.
    temperature : float
        Sharpness of the word -> sensor prior used to draw initial sensor beliefs.
    polish : bool
        After the outer GA, move single words to other sensors while the fitness rises
        (coordinate ascent; an addition to the thesis's co-evolution).
    seed : int
    """

    def __init__(
        self,
        sensors: Mapping[str, Callable] = SENSORS,
        *,
        population: int = 12,
        generations: int = 12,
        inner: dict | None = None,
        temperature: float = 0.1,
        polish: bool = True,
        seed: int = 0,
    ) -> None:
        self.polish = polish
        self.sensors = dict(sensors)
        self.population = population
        self.generations = generations
        # refine=None: the EM refinement of the default learner broadens every word's
        # model, so a word given the wrong sensor is still fitted and said, and the
        # co-evolution loses what tells sensors apart (20 generated scenes: 77 % of
        # words on the right sensor with it, 100 % without); without the refinement,
        # rare look-alike words are set aside as in the default of sessions 10-12
        self.inner = dict(
            inner or {"population": 12, "generations": 10, "patience": 4, "reject": 0.99,
                      "refine": None, "set_aside": 2}
        )
        self.temperature = temperature
        self.seed = seed
        self.observations_: list[tuple[dict[str, np.ndarray], list[tuple[str, ...]]]] = []

    def observe(self, subjects, phrases: Sequence[Sequence[str]]) -> MultiSensorLearner:
        """One observation: ``subjects`` (a list of fragments, or ``{sensor: (n, d)}``
        features) and the tutor's phrases (one word list per subject, order unknown)."""
        if isinstance(subjects, Mapping):
            feats = {k: np.atleast_2d(np.asarray(v, float)) for k, v in subjects.items()}
        else:
            feats = sense(list(subjects), self.sensors)
        if set(feats) != set(self.sensors):
            raise WordError(f"features must come from the sensors {sorted(self.sensors)}")
        ph = [check_words(p) for p in phrases]
        if not ph:
            raise WordError("an observation needs at least one phrase")
        self.observations_.append((feats, ph))
        return self

    # ------------------------------------------------------------------ fitting
    def _inner_fit(self, s: int, words: tuple[str, ...]):
        key = (s, words)
        if key in self._cache:
            return self._cache[key]
        name = self.sensor_names_[s]
        idx = [self.words_.index(w) for w in words]
        said = np.zeros((len(self.observations_), len(self.words_)), bool)
        wl = None
        if words:
            wl = WordLearner(seed=_stable_seed(self.seed, name, words), **self.inner)
            ws = set(words)
            for feats, ph in self.observations_:
                u = sorted({w for p in ph for w in p} & ws)
                if u:
                    wl.observe(feats[name], u)
            if wl.observations_:
                wl.fit()
                for q, (feats, _) in enumerate(self.observations_):
                    for w, _c in wl.describe(feats[name]):
                        said[q, self.words_.index(w)] = True
            else:
                wl = None
        self._cache[key] = (said[:, idx] if idx else said[:, :0], wl)
        return self._cache[key]

    def _score(self, genome: np.ndarray) -> float:
        said = np.zeros_like(self.truth_)
        for s in range(len(self.sensor_names_)):
            words = tuple(w for k, w in enumerate(self.words_) if genome[k] == s)
            sub, _ = self._inner_fit(s, words)
            for j, w in enumerate(words):
                said[:, self.words_.index(w)] = sub[:, j]
        # Partial qualification (§4.5.1): a word the tutor did not say counts as
        # superfluous only where the tutor said some word of the same sensor.
        t = self.truth_
        addressed = np.zeros_like(t)
        for s in range(len(self.sensor_names_)):
            cols = genome == s
            if cols.any():
                addressed[:, cols] = t[:, cols].any(axis=1, keepdims=True)
        v = np.sum(t & ~said, axis=1) + np.sum(said & ~t & addressed, axis=1)
        return float(np.mean(1.0 / (1.0 + v)))

    def fit(self, callback=None) -> MultiSensorLearner:
        """Co-evolve sensor beliefs (outer GA) and per-sensor beliefs (inner GAs)."""
        if not self.observations_:
            raise WordError("no observation to learn from")
        t0 = time.perf_counter()
        self.sensor_names_ = list(self.sensors)
        self.words_ = sorted({w for _, ph in self.observations_ for p in ph for w in p})
        q_n = len(self.observations_)
        self.truth_ = np.zeros((q_n, len(self.words_)), bool)
        for q, (_, ph) in enumerate(self.observations_):
            for p in ph:
                for w in p:
                    self.truth_[q, self.words_.index(w)] = True
        self._cache: dict = {}
        # word -> sensor prior: fitness of the word alone on each sensor (its own v only)
        sc = np.zeros((len(self.words_), len(self.sensor_names_)))
        for k, w in enumerate(self.words_):
            for s in range(len(self.sensor_names_)):
                sub, _ = self._inner_fit(s, (w,))
                v = sub[:, 0] ^ self.truth_[:, k]
                sc[k, s] = 1.0 - v.mean()
        self.word_sensor_scores_ = sc
        z = (sc - sc.max(axis=1, keepdims=True)) / max(self.temperature, 1e-9)
        p = np.exp(z)
        self.word_sensor_prior_ = p / p.sum(axis=1, keepdims=True)
        greedy = np.argmax(sc, axis=1)
        problem = _SensorBeliefProblem(self)
        cfg = GAConfig(population=self.population, generations=self.generations,
                       mutation_rate=0.4, target=1.0, patience=5)
        res = evolve(problem, cfg, seed=self.seed, initial=[greedy], callback=callback)
        best, best_fit = res.best.copy(), float(res.best_fitness)
        if self.polish:
            best, best_fit = self._polish(best, best_fit)
        self.sensor_belief_ = {w: self.sensor_names_[int(s)]
                               for w, s in zip(self.words_, best, strict=True)}
        self.fitness_ = best_fit
        self.history_ = res.history_dicts()
        self.learners_: dict[str, WordLearner | None] = {}
        for s, name in enumerate(self.sensor_names_):
            words = tuple(w for k, w in enumerate(self.words_) if best[k] == s)
            self.learners_[name] = self._inner_fit(s, words)[1]
        self.inner_fits_ = len(self._cache)
        self.fit_seconds_ = time.perf_counter() - t0
        del self._cache
        return self

    def _polish(self, g: np.ndarray, fit: float, max_passes: int = 3):
        """Coordinate ascent after the GA: move one word to another sensor while that
        raises the fitness (words in order of their prior's uncertainty)."""
        order = np.argsort(self.word_sensor_prior_.max(axis=1), kind="stable")
        for _ in range(max_passes):
            improved = False
            for k in order:
                for s in range(len(self.sensor_names_)):
                    if s == g[k]:
                        continue
                    h = g.copy()
                    h[k] = s
                    f = self._score(h)
                    if f > fit + 1e-12:
                        g, fit, improved = h, f, True
            if not improved or fit >= 1.0:
                break
        return g, fit

    def describe(self, subject) -> dict[str, list[tuple[str, float]]]:
        """Words for one subject (a fragment or ``{sensor: (d,)}``), per sensor."""
        if isinstance(subject, Mapping):
            feats = {k: np.atleast_2d(np.asarray(v, float)) for k, v in subject.items()}
        else:
            feats = sense([subject], self.sensors)
        out = {}
        for name, wl in self.learners_.items():
            out[name] = [] if wl is None else wl.describe(feats[name])
        return out


# ----------------------------------------------------------------------------- bench


def evaluate_sensors(n_train: int, seed: int = 0, n_test: int = 60, keep: float = 1.0,
                     **kw) -> dict:
    """Train on ``n_train`` generated scenes, test on ``n_test`` new ones.

    Returns word->sensor assignment accuracy, per-sensor description accuracy (the
    sensor's words for a test subject are exactly its true word for that sensor) and the
    fit time.
    """
    rng = np.random.default_rng(seed)
    ml = MultiSensorLearner(seed=seed, **kw)
    for _ in range(n_train):
        sc = make_scene(rng)
        ml.observe(sc.fragments, sc.phrases(rng, keep))
    ml.fit()
    true_sensor = {w: s for s, ws in SCENE_WORDS.items() for w in ws}
    assign = [ml.sensor_belief_[w] == true_sensor[w] for w in ml.words_]
    ok = dict.fromkeys(SCENE_WORDS, 0)
    n = 0
    for _ in range(n_test):
        sc = make_scene(rng)
        for frag, t in zip(sc.fragments, sc.truth, strict=True):
            d = ml.describe(frag)
            said = {w for ws in d.values() for w, _ in ws}
            n += 1
            for s in SCENE_WORDS:
                mine = {w for w in said if true_sensor.get(w) == s}
                ok[s] += mine == {t[s]}
    return {
        "n_train": n_train,
        "assignment": float(np.mean(assign)),
        "per_sensor": {s: ok[s] / n for s in SCENE_WORDS},
        "fit_seconds": ml.fit_seconds_,
        "words_heard": len(ml.words_),
        "fitness": ml.fitness_,
        "belief": ml.sensor_belief_,
    }


def bench_sensors(out: str | Path, quick: bool = False, log=print,
                  sizes: Sequence[int] = (5, 10, 20, 40, 80), runs: int = 3) -> dict:
    """The multi-sensor study: writes ``OUT/semantics_sensors.json`` and ``.md``."""
    import json

    out = Path(out)
    if quick:
        sizes, runs = (10, 20), 1
    rows = []
    for keep in (1.0, 0.6):
        for n in sizes:
            rs = [evaluate_sensors(n, seed=r, keep=keep) for r in range(runs)]
            row = {
                "keep": keep,
                "n_train": n,
                "assignment": float(np.mean([r["assignment"] for r in rs])),
                "per_sensor": {s: float(np.mean([r["per_sensor"][s] for r in rs]))
                               for s in SCENE_WORDS},
                "fit_seconds": float(np.mean([r["fit_seconds"] for r in rs])),
            }
            rows.append(row)
            log(f"sensors keep={keep} n={n}: assignment {100 * row['assignment']:.0f} %, "
                + ", ".join(f"{s} {100 * v:.0f} %" for s, v in row["per_sensor"].items()))
    res = {"rows": rows, "runs": runs, "target_per_sensor": 0.9}
    (out / "semantics_sensors.json").write_text(json.dumps(res, indent=1))
    L = ["# Several sensors at once (thesis §4.5) on generated scenes", "",
         "Scenes of 1–2 shapes (5 colours, 2 sizes, 3 shapes, 3 positions: 13 words, 4 "
         "soft sensors computed from the fragments). Each observation: every subject's "
         "features from every sensor and one phrase per subject, phrase-to-subject "
         "unknown. keep = probability that the tutor says each word of a phrase (1: "
         f"full phrases, 0.6: partial qualification). Mean of {runs} runs; test on 60 new "
         "scenes. Produced by `curiosa bench semantics`.", "",
         "| keep | scenes | word→sensor | " + " | ".join(SCENE_WORDS) + " | fit (s) |",
         "| --- | --- | --- | " + " | ".join("---" for _ in SCENE_WORDS) + " | --- |"]
    for r in rows:
        L.append(f"| {r['keep']} | {r['n_train']} | {100 * r['assignment']:.0f} % | "
                 + " | ".join(f"{100 * v:.0f} %" for v in r["per_sensor"].values())
                 + f" | {r['fit_seconds']:.1f} |")
    L += ["", "Target: ≥ 90 % per sensor.", ""]
    (out / "semantics_sensors.md").write_text("\n".join(L))
    return res
