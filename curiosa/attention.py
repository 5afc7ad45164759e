"""The learned visual attention scale (thesis §3.6, Algorithm 2; spec §5).

The scale p of the centre–surround feature suits some images and not others. A small
multilayer perceptron (4–3–1, sigmoid units, with biases) reads the relative histogram of
segment sizes (Eq. 20–21) and outputs p. Its weights are evolved by the project's
genetic-algorithm engine (:mod:`curiosa.evolution`) to maximise the mean thesis F-measure
of the extraction over a training set. Because an organism only decides which p each
image gets, each training image's F is tabulated once over a grid of p
(:func:`tabulate_f`); the GA then costs look-ups, not extractions.

The trained weights ship in ``curiosa/data/attention.json``; :func:`curiosa.extract_objects`
uses them when ``p=None``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ._validate import as_rgb_image
from .color import sirgb_and_saturation
from .config import PerceptionConfig, resolve_config
from .errors import CuriosaError, ParameterError

#: The p grid of the thesis's exhaustive search (§3.6.1): 0.20, 0.21, ..., 0.50.
P_GRID = np.round(np.arange(0.20, 0.5001, 0.01), 2)
N_FEATURES = 4
WEIGHTS_FILE = "attention.json"


class AttentionError(CuriosaError):
    """A missing, corrupt or incompatible attention-estimator weight file."""


def segment_size_histogram(labels: np.ndarray) -> np.ndarray:
    """Relative histogram of segment sizes, Eq. 20–21.

    Parameters
    ----------
    labels : (H, W) int ndarray
        A segmentation (labels 0..n-1).

    Returns
    -------
    (4,) float32 ndarray, sums to 1 (or all 0 when no segment falls in a bin)
        Fractions of the segments covering >= 1/10 of the image, [1/100, 1/10),
        [1/1000, 1/100) and [1/10000, 1/1000); smaller segments are left out (Eq. 20).
    """
    sizes = np.bincount(labels.ravel()).astype(np.float64) / labels.size
    sizes = sizes[sizes > 0]
    edges = [1e-4, 1e-3, 1e-2, 1e-1, np.inf]
    counts = np.histogram(sizes, bins=edges)[0][::-1].astype(np.float64)
    total = counts.sum()
    return (counts / total if total > 0 else counts).astype(np.float32)


def attention_features(
    image: np.ndarray, config: str | PerceptionConfig = "default", channels=None
) -> np.ndarray:
    """The estimator's input for one image: :func:`segment_size_histogram` of the
    configured segmentation *before* small regions are folded away (``min_size=0``), so
    that the finest bin is populated in every configuration."""
    from .segmentation import segment_channels

    if channels is None:
        theta, phi, lum, _ = sirgb_and_saturation(as_rgb_image(image))
    else:
        theta, phi, lum = channels
    labels = segment_channels(theta, phi, lum, resolve_config(config, min_size=0.0))
    return segment_size_histogram(labels)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -50, 50)))


@dataclass
class _Shapes:
    n_in: int = N_FEATURES
    n_hidden: int = 3

    @property
    def n_weights(self) -> int:
        return self.n_hidden * (self.n_in + 1) + (self.n_hidden + 1)


class AttentionScaleEstimator:
    """MLP 4–3–1 mapping the segment-size histogram to the attention scale p.

    Parameters
    ----------
    hidden : int
        Hidden sigmoid units (the thesis's 3).
    p_range : (float, float)
        The output in (0, 1) is p, clipped to this range (the thesis's useful range).
    population, generations, mutation_rate, elite : GA parameters
        Defaults follow the thesis: elitism, 5 % mutation, ~30 generations.
    random_state : int
        Seed of the GA.

    Attributes
    ----------
    weights_ : (n_weights,) float64 ndarray
        The evolved genome: hidden weights and biases, then output weights and bias.
    fitness_curve_ : list of dict
        Best and mean fitness per generation (Fig. 22).
    train_f_ : float
        Mean F over the training images at the predicted p.
    """

    def __init__(
        self,
        hidden: int = 3,
        p_range: tuple[float, float] = (0.2, 0.5),
        population: int = 60,
        generations: int = 40,
        mutation_rate: float = 0.05,
        elite: int = 1,
        random_state: int = 0,
    ) -> None:
        self.hidden = hidden
        self.p_range = p_range
        self.population = population
        self.generations = generations
        self.mutation_rate = mutation_rate
        self.elite = elite
        self.random_state = random_state

    # -- the network ---------------------------------------------------------------------
    def _forward(self, weights: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Outputs in (0, 1) for a stack of genomes (g, n_w) and features (n, 4): (g, n)."""
        s = _Shapes(x.shape[1], self.hidden)
        w = np.atleast_2d(weights)
        k = s.n_hidden * s.n_in
        w1 = w[:, :k].reshape(-1, s.n_hidden, s.n_in)
        b1 = w[:, k : k + s.n_hidden]
        w2 = w[:, k + s.n_hidden : k + 2 * s.n_hidden]
        b2 = w[:, -1]
        hidden = _sigmoid(np.einsum("ghi,ni->gnh", w1, x) + b1[:, None, :])
        return _sigmoid(np.einsum("gnh,gh->gn", hidden, w2) + b2[:, None])

    def _to_p(self, out: np.ndarray) -> np.ndarray:
        lo, hi = self.p_range
        return np.clip(out, lo, hi)

    # -- learning ------------------------------------------------------------------------
    def fit(self, features: np.ndarray, f_table: np.ndarray, grid: np.ndarray = P_GRID,
            callback=None) -> AttentionScaleEstimator:
        """Evolve the weights so that the predicted p maximises the mean F.

        Parameters
        ----------
        features : (n, 4) float ndarray
            Segment-size histograms of the training images.
        f_table : (n, len(grid)) float ndarray
            Each image's F-measure at each p of ``grid`` (:func:`tabulate_f`).
        grid : (m,) float ndarray, increasing
        callback : callable, optional
            Called with each GA generation (progress display).
        """
        from .evolution import GAConfig, RealVectorProblem, evolve

        x = np.asarray(features, np.float64)
        table = np.asarray(f_table, np.float64)
        grid = np.asarray(grid, np.float64)
        if x.ndim != 2 or x.shape[1] != N_FEATURES:
            raise ParameterError(f"features must have shape (n, {N_FEATURES}), got {x.shape}")
        if table.shape != (x.shape[0], grid.size):
            raise ParameterError(
                f"f_table must have shape ({x.shape[0]}, {grid.size}), got {table.shape}"
            )
        rows = np.arange(x.shape[0])

        def batch_fitness(genomes: np.ndarray) -> np.ndarray:
            p = self._to_p(self._forward(genomes, x))  # (g, n)
            # Linear interpolation of each image's F(p) on the grid.
            pos = np.interp(p, grid, np.arange(grid.size))
            i0 = np.clip(np.floor(pos).astype(int), 0, grid.size - 1)
            i1 = np.clip(i0 + 1, 0, grid.size - 1)
            t = pos - i0
            f = table[rows, i0] * (1 - t) + table[rows, i1] * t
            return f.mean(axis=1)

        shapes = _Shapes(N_FEATURES, self.hidden)
        problem = RealVectorProblem(
            lambda g: float(batch_fitness(g[None])[0]),
            dim=shapes.n_weights,
            low=-8.0,
            high=8.0,
            sigma=1.0,
            gene_rate=0.3,
            batch_fn=batch_fitness,
        )
        cfg = GAConfig(
            population=self.population,
            generations=self.generations,
            elite=self.elite,
            mutation_rate=max(self.mutation_rate, 0.0),
            crossover_rate=0.9,
        )
        result = evolve(problem, cfg, seed=self.random_state, callback=callback)
        self.weights_ = np.asarray(result.best, np.float64)
        self.fitness_curve_ = result.history_dicts()
        self.train_f_ = float(result.best_fitness)
        self.n_features_in_ = N_FEATURES
        return self

    def predict(self, features: np.ndarray) -> np.ndarray:
        """p for each row of ``features`` ((n, 4) or (4,)); returns (n,) or a float."""
        if not hasattr(self, "weights_"):
            raise AttentionError("the attention estimator is not trained (call fit or load)")
        x = np.asarray(features, np.float64)
        single = x.ndim == 1
        x = np.atleast_2d(x)
        if x.shape[1] != N_FEATURES:
            raise ParameterError(f"features must have {N_FEATURES} columns, got {x.shape}")
        p = self._to_p(self._forward(self.weights_, x))[0]
        return float(p[0]) if single else p

    # -- persistence ---------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "format": "curiosa-attention",
            "version": 1,
            "hidden": self.hidden,
            "p_range": list(self.p_range),
            "weights": [float(v) for v in self.weights_],
            "train_f": getattr(self, "train_f_", None),
            "fitness_curve": getattr(self, "fitness_curve_", []),
            "meta": getattr(self, "meta_", {}),
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write the weights (and training summary) as JSON."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))

    @classmethod
    def from_dict(cls, d: dict, source: str = "weights") -> AttentionScaleEstimator:
        if not isinstance(d, dict) or d.get("format") != "curiosa-attention":
            raise AttentionError(f"{source}: not a curiosa attention-estimator file")
        est = cls(hidden=int(d["hidden"]), p_range=tuple(d["p_range"]))
        w = np.asarray(d["weights"], np.float64)
        if w.size != _Shapes(N_FEATURES, est.hidden).n_weights:
            raise AttentionError(f"{source}: {w.size} weights do not fit a 4-{est.hidden}-1 MLP")
        est.weights_ = w
        est.train_f_ = d.get("train_f")
        est.fitness_curve_ = d.get("fitness_curve", [])
        est.meta_ = d.get("meta", {})
        est.n_features_in_ = N_FEATURES
        return est

    @classmethod
    def load(cls, path: str | os.PathLike) -> AttentionScaleEstimator:
        """Read weights written by :meth:`save`."""
        p = Path(path)
        try:
            d = json.loads(p.read_text())
        except FileNotFoundError:
            raise AttentionError(f"{p}: no such file") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise AttentionError(f"{p}: corrupt weight file ({exc})") from None
        return cls.from_dict(d, str(p))


_SHIPPED: AttentionScaleEstimator | None = None


def shipped_weights_path() -> Path:
    """Where the package's trained weights live."""
    return Path(str(resources.files("curiosa") / "data" / WEIGHTS_FILE))


def estimator_available() -> bool:
    """True when trained weights ship with the package."""
    return shipped_weights_path().is_file()


def shipped_estimator() -> AttentionScaleEstimator:
    """The trained estimator shipped in the package (loaded once)."""
    global _SHIPPED
    if _SHIPPED is None:
        path = shipped_weights_path()
        if not path.is_file():
            raise AttentionError(
                f"no trained attention estimator at {path}; run `curiosa train-attention` "
                "or pass p explicitly"
            )
        _SHIPPED = AttentionScaleEstimator.load(path)
    return _SHIPPED


def estimate_p(
    image: np.ndarray,
    config: str | PerceptionConfig = "default",
    channels=None,
    estimator: AttentionScaleEstimator | None = None,
) -> float:
    """The attention scale p the learned estimator picks for ``image``.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
    config : str or PerceptionConfig
        The segmentation used for the feature.
    channels : (theta, phi, l), optional
        Precomputed siRGB channels of ``image``.
    estimator : AttentionScaleEstimator, optional
        Defaults to the shipped one.

    Returns
    -------
    float in the estimator's p_range
    """
    est = estimator or shipped_estimator()
    return float(est.predict(attention_features(image, config, channels)))


# -- tabulating F(p) -------------------------------------------------------------------------


def tabulate_f(
    image: np.ndarray,
    mask: np.ndarray,
    grid: np.ndarray = P_GRID,
    config: str | PerceptionConfig = "default",
) -> tuple[np.ndarray, np.ndarray]:
    """Thesis F-measure (Eq. 12, alpha = 0.5) of the extraction at every p of ``grid``.

    Colour conversion and segmentation are done once; only the p-dependent saliency and
    the selection are repeated.

    Returns
    -------
    f : (len(grid),) float64 ndarray
    features : (4,) float32 ndarray
        The image's :func:`attention_features`.
    """
    from .extraction import fragments_from_map
    from .metrics import thesis_prf
    from .saliency import saliency_from_channels
    from .segmentation import segment_channels

    cfg = resolve_config(config)
    img = as_rgb_image(image)
    theta, phi, lum, sat = sirgb_and_saturation(img)
    labels = segment_channels(theta, phi, lum, cfg)
    gt = np.asarray(mask, bool)
    out = np.zeros(len(grid))
    for i, p in enumerate(grid):
        sal, _, _ = saliency_from_channels(theta, phi, lum, sat, float(p), cfg)
        frags, _ = fragments_from_map(img, labels, sal, cfg)
        pred = np.zeros(gt.shape, bool)
        for f in frags:
            pred |= f.mask
        out[i] = thesis_prf(pred, gt).f
    return out, attention_features(img, cfg, (theta, phi, lum))
