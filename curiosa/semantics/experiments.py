"""The colour-naming experiments of thesis §4.6.1 redone on COIL-100 (spec §9).

- :func:`cross_validate`: exact-set accuracy (the object's words equal its tags) and
  per-word precision / recall, by repeated k-fold cross-validation over the 38 tagged
  training objects (the thesis split objects in half; the held-out objects are not here);
- :func:`learning_curve`: Fig. 38. Each run splits the objects at random into a pool and a
  test half; for n = 1..13 the training set is drawn from the pool, in random order, an
  object being taken while one of its colours has been seen fewer than n times (capped at
  what the pool holds: black and gray name only two objects each); mean ± sd over runs;
- :func:`resubstitution`, :func:`view_split` and :func:`tag_visibility`: what these tags,
  images and features allow: the objects described after learning them, the thesis's
  wording of the split (images, not objects, in halves), and the share of each object's
  pixels in each word's colour window;
- :func:`wcs_chart`: Fig. 36, every World Color Survey chip (CIELAB) named by the learner;
- the same for warm / cool / neutral.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DatasetError, ParameterError
from .coil import (
    COLOUR_WORDS,
    WORD_RGB,
    CoilObject,
    default_coil_dir,
    feature_space,
    lab_to_rgb,
    load_tags,
    object_features,
    pixel_features,
    pixel_word_shares,
)

__all__ = [
    "CoilData",
    "cross_validate",
    "fit_on",
    "learning_curve",
    "resubstitution",
    "tag_visibility",
    "view_split",
    "load_wcs",
    "wcs_names",
    "wcs_chart",
    "plot_learning_curve",
]


@dataclass
class CoilData:
    """Tagged COIL objects with their features (computed once)."""

    objects: list[CoilObject]
    features: dict[int, tuple[np.ndarray, np.ndarray]]
    seconds: float

    @classmethod
    def load(
        cls,
        coil_dir: str | Path | None = None,
        views: Sequence[int] | None = None,
        features: str = "default",
        **overrides,
    ) -> CoilData:
        """Features of every tagged object (:func:`~.coil.object_features` with the
        feature set ``features`` and ``overrides``)."""
        d = Path(coil_dir) if coil_dir is not None else default_coil_dir()
        objs = load_tags(d)
        t0 = time.perf_counter()
        kw = dict(overrides) if views is None else {"views": tuple(views), **overrides}
        feats = {
            o.number: object_features(o.number, coil_dir=d, features=features, **kw)
            for o in objs
        }
        return cls(objs, feats, time.perf_counter() - t0)

    @classmethod
    def load_pixels(cls, coil_dir: str | Path | None = None, **kw) -> CoilData:
        """Features of every tagged object from its pixels (:func:`~.coil.pixel_features`
        with ``kw``) instead of its segments."""
        d = Path(coil_dir) if coil_dir is not None else default_coil_dir()
        objs = load_tags(d)
        t0 = time.perf_counter()
        feats = {o.number: pixel_features(o.number, coil_dir=d, **kw) for o in objs}
        return cls(objs, feats, time.perf_counter() - t0)

    def words(self, task: str) -> list[str]:
        return sorted({w for o in self.objects for w in o.words(task)})


def fit_on(make_model: Callable, data: CoilData, idx, task: str):
    """A fresh ``make_model()`` given the objects ``idx`` (their ``task`` words) and
    fitted: (model, seconds of ``fit`` alone)."""
    m = make_model()
    for i in idx:
        o = data.objects[i]
        x, w = data.features[o.number]
        m.observe(x, o.words(task), w)
    t0 = time.perf_counter()
    m.fit()
    return m, time.perf_counter() - t0


def _describe(m, data: CoilData, i: int) -> tuple[str, ...]:
    x, w = data.features[data.objects[i].number]
    return tuple(sorted(word for word, _ in m.describe(x, w)))


def cross_validate(
    make_model: Callable,
    data: CoilData,
    task: str = "colour",
    folds: int = 5,
    repeats: int = 2,
    seed: int = 0,
) -> dict:
    """Repeated k-fold cross-validation over objects.

    Parameters
    ----------
    make_model : callable
        ``make_model() -> model`` with ``observe``, ``fit``, ``describe``; called anew per
        fold (pass a seed inside if the model takes one).
    task : {"colour", "temperature"}

    Returns
    -------
    dict with ``exact`` (mean exact-set accuracy), ``exact_sd`` (over repeats),
    ``per_word`` {word: {precision, recall, support}}, ``fit_seconds`` (mean per fold),
    ``errors`` (list of [object, tags, said]) of the first repeat.
    """
    n = len(data.objects)
    if n < folds:
        raise DatasetError(f"{n} objects cannot make {folds} folds")
    words = data.words(task)
    accs, fit_t = [], []
    tp = dict.fromkeys(words, 0)
    fp = dict.fromkeys(words, 0)
    fn = dict.fromkeys(words, 0)
    errors = []
    for r in range(repeats):
        rng = np.random.default_rng(seed + 1000 * r)
        perm = rng.permutation(n)
        ok = 0
        for f in np.array_split(perm, folds):
            test = set(int(i) for i in f)
            train = [int(i) for i in perm if int(i) not in test]
            m, dt = fit_on(make_model, data, train, task)
            fit_t.append(dt)
            for i in sorted(test):
                truth = data.objects[i].words(task)
                said = _describe(m, data, i)
                ok += said == truth
                for w in words:
                    tp[w] += (w in said) and (w in truth)
                    fp[w] += (w in said) and (w not in truth)
                    fn[w] += (w not in said) and (w in truth)
                if r == 0 and said != truth:
                    errors.append([data.objects[i].number, list(truth), list(said)])
        accs.append(ok / n)
    per_word = {
        w: {
            "precision": tp[w] / (tp[w] + fp[w]) if tp[w] + fp[w] else float("nan"),
            "recall": tp[w] / (tp[w] + fn[w]) if tp[w] + fn[w] else float("nan"),
            "support": (tp[w] + fn[w]) // repeats,
        }
        for w in words
    }
    return {
        "exact": float(np.mean(accs)),
        "exact_sd": float(np.std(accs)),
        "exact_runs": [float(a) for a in accs],
        "per_word": per_word,
        "fit_seconds": float(np.mean(fit_t)),
        "errors": sorted(errors),
        "folds": folds,
        "repeats": repeats,
    }


def resubstitution(make_model: Callable, data: CoilData, task: str = "colour") -> dict:
    """Fit on every object and describe the same objects: what the model can express
    of the tags with these features (no generalisation asked).

    Returns ``{"exact", "errors": [[object, tags, said], ...]}``."""
    every = range(len(data.objects))
    m, _ = fit_on(make_model, data, every, task)
    errors = []
    for i in every:
        truth = data.objects[i].words(task)
        said = _describe(m, data, i)
        if said != truth:
            errors.append([data.objects[i].number, list(truth), list(said)])
    n = len(data.objects)
    return {"exact": (n - len(errors)) / n, "errors": errors}


def view_split(
    make_model: Callable,
    task: str = "colour",
    unit: str = "object",
    repeats: int = 5,
    seed: int = 0,
    views: Sequence[int] = tuple(range(0, 360, 30)),
    coil_dir: str | Path | None = None,
    features: str = "default",
) -> dict:
    """The thesis's wording of §4.6.1: *the images* split at random in two halves, one
    to learn from and one to test on, so that other views of every test object are
    learned (the spec and :func:`cross_validate` split *objects*).

    Parameters
    ----------
    unit : {"object", "image"}
        ``"object"``: an object's learning views form one observation, its test views
        one description; ``"image"``: every view is an observation and is described
        on its own.
    repeats : int
        Random splits (seeds ``seed``, ``seed + 1``, ...).

    Returns
    -------
    dict with ``exact`` (mean over repeats), ``exact_sd``, ``exact_runs``, ``tests``
    (descriptions scored per repeat).
    """
    if unit not in ("object", "image"):
        raise ParameterError(f"unit must be 'object' or 'image', got {unit!r}")
    if repeats < 1:
        raise ParameterError(f"repeats must be >= 1, got {repeats!r}")
    d = Path(coil_dir) if coil_dir is not None else default_coil_dir()
    objs = load_tags(d)
    views = list(views)
    images = [(k, v) for k in range(len(objs)) for v in views]
    accs, n_tests = [], 0
    for r in range(repeats):
        rng = np.random.default_rng(seed + r)
        perm = rng.permutation(len(images))
        learn = {images[int(i)] for i in perm[: len(images) // 2]}
        m = make_model()
        tests: list[tuple[int, list[int]]] = []
        for k, o in enumerate(objs):
            tr = [v for v in views if (k, v) in learn]
            te = [v for v in views if (k, v) not in learn]
            groups_tr = [tr] if unit == "object" else [[v] for v in tr]
            for g in groups_tr:
                if g:
                    x, w = object_features(o.number, views=tuple(g), coil_dir=d,
                                           features=features)
                    m.observe(x, o.words(task), w)
            if unit == "object":
                tests += [(k, te)] if te else []
            else:
                tests += [(k, [v]) for v in te]
        m.fit()
        ok = 0
        for k, te in tests:
            x, w = object_features(objs[k].number, views=tuple(te), coil_dir=d,
                                   features=features)
            said = tuple(sorted(word for word, _ in m.describe(x, w)))
            ok += said == objs[k].words(task)
        accs.append(ok / len(tests))
        n_tests = len(tests)
    return {"exact": float(np.mean(accs)), "exact_sd": float(np.std(accs)),
            "exact_runs": [float(a) for a in accs], "tests": n_tests, "unit": unit,
            "repeats": repeats}


def tag_visibility(
    numbers: Sequence[int],
    words: Sequence[str] = COLOUR_WORDS,
    views: Sequence[int] = (0, 120, 240),
    coil_dir: str | Path | None = None,
) -> dict[int, dict[str, float]]:
    """For each object, the largest share of its pixels, over ``views`` (default: the
    views the annotator looked at, ``TAGS.md``), whose colour lies in each word's
    CIELAB window (:func:`~.coil.pixel_word_shares`): whether the images show a
    tagged colour at all, before any segmentation or learning."""
    from .. import load_image

    d = Path(coil_dir) if coil_dir is not None else default_coil_dir()
    out = {}
    for n in numbers:
        best = dict.fromkeys(words, 0.0)
        for v in views:
            path = d / f"obj{n}__{v}.png"
            if not path.is_file():
                raise DatasetError(f"missing COIL image {path}")
            sh = pixel_word_shares(load_image(path), words)
            best = {w: max(best[w], sh[w]) for w in words}
        out[int(n)] = best
    return out


def _pick_exposures(objs: list[CoilObject], pool: list[int], n: int, rng, task: str):
    avail: dict[str, int] = {}
    for i in pool:
        for w in objs[i].words(task):
            avail[w] = avail.get(w, 0) + 1
    need = {w: min(n, c) for w, c in avail.items()}
    seen = dict.fromkeys(avail, 0)
    chosen = []
    for i in rng.permutation(pool):
        ws = objs[int(i)].words(task)
        if any(seen[w] < need[w] for w in ws):
            chosen.append(int(i))
            for w in ws:
                seen[w] += 1
        if all(seen[w] >= need[w] for w in avail):
            break
    return chosen


def learning_curve(
    make_model: Callable[[int], object],
    data: CoilData,
    exposures: int = 13,
    runs: int = 10,
    seed: int = 0,
    task: str = "colour",
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Fig. 38: exact-set accuracy on a test half against exposures per colour.

    ``make_model(seed)`` builds a fresh model. Returns ``{"exposures", "mean", "sd",
    "runs" (runs x exposures), "train_size" (mean objects used)}``.
    """
    n = len(data.objects)
    acc = np.zeros((runs, exposures))
    size = np.zeros((runs, exposures))
    for r in range(runs):
        rng = np.random.default_rng(seed + r)
        perm = [int(i) for i in rng.permutation(n)]
        pool, test = perm[: n // 2], perm[n // 2 :]
        for e in range(1, exposures + 1):
            train = _pick_exposures(data.objects, pool, e, rng, task)
            m, _ = fit_on(lambda s=seed + r: make_model(s), data, train, task)
            ok = sum(_describe(m, data, i) == data.objects[i].words(task) for i in test)
            acc[r, e - 1] = ok / len(test)
            size[r, e - 1] = len(train)
            if progress is not None:
                progress(r * exposures + e, runs * exposures)
    return {
        "exposures": list(range(1, exposures + 1)),
        "mean": acc.mean(axis=0).tolist(),
        "sd": acc.std(axis=0).tolist(),
        "runs": acc.tolist(),
        "train_size": size.mean(axis=0).tolist(),
    }


def plot_learning_curve(curves: dict[str, dict], path: str | Path, title: str = "") -> Path:
    """PNG of one or several learning curves (mean ± sd), like Fig. 38."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    for name, c in curves.items():
        x = np.array(c["exposures"])
        m = 100 * np.array(c["mean"])
        s = 100 * np.array(c["sd"])
        ax.plot(x, m, marker="o", label=name)
        ax.fill_between(x, m - s, m + s, alpha=0.2)
    ax.axhline(38, color="gray", lw=0.8, ls=":")
    ax.axhline(80, color="gray", lw=0.8, ls=":")
    ax.set_xlabel("exposures of each colour")
    ax.set_ylabel("test objects described exactly (%)")
    ax.set_ylim(0, 100)
    ax.set_xticks(np.arange(1, 14))
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title(title or "Learning colour names (COIL-100, cf. thesis Fig. 38)")
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p)
    plt.close(fig)
    return p


def default_wcs_dir() -> Path:
    return default_coil_dir().parent / "wcs"


def load_wcs(wcs_dir: str | Path | None = None) -> dict:
    """The 330 WCS chips: ``row`` (0..9 for A..J), ``col`` (0..40), ``lab`` (330, 3)."""
    d = Path(wcs_dir) if wcs_dir is not None else default_wcs_dir()
    f = d / "cnum-vhcm-lab-new.txt"
    if not f.is_file():
        raise DatasetError(f"no WCS chip table {f}")
    rows, cols, labs = [], [], []
    for line in f.read_text().splitlines():
        parts = line.split("\t")
        if len(parts) < 9:
            continue
        rows.append("ABCDEFGHIJ".index(parts[1].strip()))
        cols.append(int(parts[2]))
        labs.append([float(parts[6]), float(parts[7]), float(parts[8])])
    if len(labs) != 330:
        raise DatasetError(f"{f}: expected 330 chips, read {len(labs)}")
    return {"row": np.array(rows), "col": np.array(cols), "lab": np.array(labs)}


def wcs_names(learner, wcs: dict, space: str = "shade", k_l: float = 2.0) -> list[str | None]:
    """The word the learner gives each chip (one feature per chip, its CIELAB colour in
    the learner's feature space, :func:`~.coil.feature_space`), None if unnamed."""
    return [w for w, _ in learner.classify(feature_space(wcs["lab"], space, k_l))]


def wcs_chart(
    learners: dict[str, object],
    path: str | Path,
    wcs: dict | None = None,
    space: str = "shade",
    k_l: float = 2.0,
) -> tuple[Path, dict]:
    """Fig. 36: the WCS chart, then one panel per learner with each chip painted in the
    colour of the word it is given (hatched grey when unnamed); ``space`` and ``k_l``
    give the feature space the learners were trained in."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    wcs = wcs or load_wcs()
    n = 1 + len(learners)
    fig, axes = plt.subplots(n, 1, figsize=(10, 2.3 * n), dpi=110)
    axes = np.atleast_1d(axes)
    grid = np.full((10, 41, 3), 255, np.uint8)
    grid[wcs["row"], wcs["col"]] = lab_to_rgb(wcs["lab"])
    axes[0].imshow(grid, interpolation="nearest")
    axes[0].set_title("World Color Survey chart (330 chips, CIELAB rendered in sRGB)")
    names_out = {}
    for ax, (title, lr) in zip(axes[1:], learners.items(), strict=False):
        names = wcs_names(lr, wcs, space, k_l)
        names_out[title] = names
        g = np.full((10, 41, 3), 255, np.uint8)
        for r, c, nm in zip(wcs["row"], wcs["col"], names, strict=False):
            g[r, c] = WORD_RGB.get(nm, (128, 128, 128)) if nm else (200, 200, 200)
        ax.imshow(g, interpolation="nearest")
        for r, c, nm in zip(wcs["row"], wcs["col"], names, strict=False):
            if nm is None:
                ax.text(c, r, "·", ha="center", va="center", fontsize=6)
        used = sorted({nm for nm in names if nm})
        ax.set_title(f"{title}: " + ", ".join(used))
    for ax in axes:
        ax.set_yticks(range(10))
        ax.set_yticklabels(list("ABCDEFGHIJ"), fontsize=7)
        ax.set_xticks(range(0, 41, 5))
        ax.tick_params(labelsize=7)
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p)
    plt.close(fig)
    return p, names_out


