"""A generic genetic-algorithm engine (thesis §4.3.3, Fig. 33; spec §9).

One engine serves every evolutionary search in curiosa: the attention-scale MLP (a
real-valued genome of network weights, fitness = mean F-measure, thesis §3.6.4) and the
evolution of beliefs about word meanings (genomes are beliefs, thesis §4.3.3). The
*problem* says what a genome is (how to create, score, recombine and mutate one); the
*engine* does the rest:

- **selection** of parents: roulette wheel, ``P_i = fit_i / sum_j fit_j`` (Eq. 28), or
  tournament. Eq. 28 needs non-negative fitness: when some fitness is negative the wheel
  uses ``fit_i - min_j fit_j + eps`` (documented shift, same ranking);
- **elitism**: the ``elite`` best organisms pass unchanged, so the best fitness never
  decreases (§4.3.3.3);
- **crossover** with probability ``crossover_rate`` (otherwise the parents are copied);
- **mutation** of each offspring with probability ``mutation_rate`` at ``strength`` 1;
- **saturation control** (Eq. 27): ``rho = 1 - unique / total`` over the genomes' keys;
  when ``rho > saturation`` every organism but the best is mutated with strength
  ``saturation_strength`` (the thesis's "mutated with increased probability");
- **stopping**: after ``generations``, when the best fitness reaches ``target``, or after
  ``patience`` generations without improvement;
- a **history** of best / mean fitness and saturation per generation (Fig. 22-like
  curves), an optional progress callback, and a cache of fitness by genome key so that
  elites and duplicates are not scored twice.

Everything random draws from one seeded :class:`numpy.random.Generator`, so a run is
reproducible given its seed.

Examples
--------
>>> import numpy as np
>>> c = np.array([0.3, -0.2])
>>> prob = RealVectorProblem(lambda x: -float(np.sum((x - c) ** 2)), dim=2,
...                          low=-1.0, high=1.0, sigma=0.1)
>>> res = evolve(prob, GAConfig(population=30, generations=60), seed=1)
>>> bool(np.allclose(res.best, c, atol=0.05))
True
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np

from .errors import ParameterError

G = TypeVar("G")

__all__ = [
    "GAConfig",
    "GAResult",
    "Generation",
    "Problem",
    "RealVectorProblem",
    "BitStringProblem",
    "evolve",
    "roulette_select",
    "tournament_select",
    "one_point_crossover",
    "uniform_crossover",
    "blend_crossover",
    "gaussian_mutation",
    "bit_flip_mutation",
    "saturation",
]


class Problem(Generic[G]):
    """What the engine needs to know about a search problem.

    Subclass and implement :meth:`random_genome`, :meth:`fitness` (or
    :meth:`fitness_many`), :meth:`crossover` and :meth:`mutate`; :meth:`repair` and
    :meth:`key` have sensible defaults. Higher fitness is better.
    """

    def random_genome(self, rng: np.random.Generator) -> G:
        """A new genome for the first generation."""
        raise NotImplementedError

    def fitness(self, genome: G) -> float:
        """Score of one genome (higher is better)."""
        raise NotImplementedError

    def fitness_many(self, genomes: Sequence[G]) -> np.ndarray:
        """Scores of several genomes; override to batch or vectorise."""
        return np.array([float(self.fitness(g)) for g in genomes], dtype=float)

    def crossover(self, a: G, b: G, rng: np.random.Generator) -> tuple[G, G]:
        """Two offspring of parents ``a`` and ``b``."""
        raise NotImplementedError

    def mutate(self, genome: G, rng: np.random.Generator, strength: float) -> G:
        """A mutated copy of ``genome``; ``strength`` 1 is the normal mutation, larger is
        harder (used by saturation control)."""
        raise NotImplementedError

    def repair(self, genome: G, rng: np.random.Generator) -> G:
        """Bring an offspring back into the feasible set (default: unchanged)."""
        return genome

    def key(self, genome: G) -> Hashable:
        """A hashable identity of a genome, for saturation and the fitness cache."""
        if isinstance(genome, np.ndarray):
            return (genome.dtype.str, genome.shape, genome.tobytes())
        return repr(genome)


@dataclass(frozen=True)
class GAConfig:
    """Parameters of :func:`evolve`.

    Attributes
    ----------
    population : int
        Organisms per generation (>= 2).
    generations : int
        Maximum number of generations after the first (>= 0).
    elite : int
        Best organisms copied unchanged into the next generation (>= 0, < population).
    crossover_rate : float
        Probability that two selected parents are recombined (else copied).
    mutation_rate : float
        Probability that an offspring is mutated.
    selection : {"roulette", "tournament"}
        Parent selection: fitness-proportionate (Eq. 28) or tournament.
    tournament_size : int
        Competitors per tournament.
    saturation : float
        Threshold on rho (Eq. 27) above which every organism but the best is mutated
        hard; the thesis uses 0.5. Values >= 1 disable the control.
    saturation_strength : float
        ``strength`` passed to :meth:`Problem.mutate` in that case.
    target : float or None
        Stop as soon as the best fitness is >= target.
    patience : int or None
        Stop after this many generations without improvement of the best fitness.
    """

    population: int = 40
    generations: int = 50
    elite: int = 1
    crossover_rate: float = 0.8
    mutation_rate: float = 0.2
    selection: str = "roulette"
    tournament_size: int = 3
    saturation: float = 0.5
    saturation_strength: float = 3.0
    target: float | None = None
    patience: int | None = None

    def __post_init__(self) -> None:
        checks = {
            "population": self.population >= 2,
            "generations": self.generations >= 0,
            "elite": 0 <= self.elite < self.population,
            "crossover_rate": 0.0 <= self.crossover_rate <= 1.0,
            "mutation_rate": 0.0 <= self.mutation_rate <= 1.0,
            "selection": self.selection in ("roulette", "tournament"),
            "tournament_size": self.tournament_size >= 1,
            "saturation": self.saturation >= 0.0,
            "saturation_strength": self.saturation_strength > 0.0,
            "patience": self.patience is None or self.patience >= 1,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ParameterError(f"invalid GA parameter {bad[0]}: {getattr(self, bad[0])!r}")


@dataclass(frozen=True)
class Generation:
    """Statistics of one generation (one row of the history)."""

    index: int
    best: float
    mean: float
    saturation: float
    evaluations: int


@dataclass
class GAResult(Generic[G]):
    """Outcome of :func:`evolve`.

    Attributes
    ----------
    best : genome
        The best genome ever seen.
    best_fitness : float
    population : list of genomes
        The last generation, sorted best first.
    fitness : (population,) ndarray
        Their fitness.
    history : list of Generation
        One row per generation, the first (random) generation included.
    evaluations : int
        Fitness evaluations actually computed (cache hits excluded).
    stopped : str
        ``"generations"``, ``"target"`` or ``"patience"``.
    """

    best: G
    best_fitness: float
    population: list[G]
    fitness: np.ndarray
    history: list[Generation] = field(default_factory=list)
    evaluations: int = 0
    stopped: str = "generations"

    def curves(self) -> dict[str, list[float]]:
        """History as columns: ``{"generation", "best", "mean", "saturation"}``."""
        return {
            "generation": [float(h.index) for h in self.history],
            "best": [h.best for h in self.history],
            "mean": [h.mean for h in self.history],
            "saturation": [h.saturation for h in self.history],
        }

    def history_dicts(self) -> list[dict[str, Any]]:
        """History as a JSON-ready list of dicts."""
        return [asdict(h) for h in self.history]


# ----------------------------------------------------------------------------- selection


def roulette_select(fitness: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` parents drawn with probability ``fit_i / sum fit`` (Eq. 28).

    Negative fitness is shifted so the worst organism gets a tiny weight; all-equal
    fitness gives uniform probabilities.
    """
    f = np.asarray(fitness, dtype=float)
    if not np.all(np.isfinite(f)):
        f = np.where(np.isfinite(f), f, np.nanmin(np.where(np.isfinite(f), f, np.inf)))
    if f.min() < 0:
        f = f - f.min()
    total = f.sum()
    if total <= 0:
        return rng.integers(0, len(f), size=n)
    eps = 1e-12 * total
    p = (f + eps) / (total + eps * len(f))
    return rng.choice(len(f), size=n, p=p)


def tournament_select(
    fitness: np.ndarray, n: int, rng: np.random.Generator, size: int = 3
) -> np.ndarray:
    """Indices of ``n`` parents, each the fittest of ``size`` organisms drawn at random."""
    f = np.asarray(fitness, dtype=float)
    cand = rng.integers(0, len(f), size=(n, size))
    return cand[np.arange(n), np.argmax(f[cand], axis=1)]


def saturation(keys: Sequence[Hashable]) -> float:
    """Population saturation ``rho = 1 - unique / total`` (Eq. 27)."""
    if not keys:
        return 0.0
    return 1.0 - len(set(keys)) / len(keys)


# ----------------------------------------------------------------------------- engine


def evolve(
    problem: Problem[G],
    config: GAConfig | None = None,
    *,
    seed: int | np.random.Generator | None = 0,
    initial: Sequence[G] | None = None,
    callback: Callable[[Generation], bool | None] | None = None,
) -> GAResult[G]:
    """Run the genetic algorithm on ``problem``.

    Parameters
    ----------
    problem : Problem
        Supplies genome creation, fitness, crossover, mutation (and optionally repair
        and key).
    config : GAConfig, optional
        Engine parameters (defaults of :class:`GAConfig`).
    seed : int, Generator or None
        Seed of the run's random generator (a Generator is used as is).
    initial : sequence of genomes, optional
        Genomes placed in the first generation (e.g. the previous best, for a warm
        start); the rest is filled with :meth:`Problem.random_genome`.
    callback : callable, optional
        Called with each generation's :class:`Generation`; returning True stops the run.

    Returns
    -------
    GAResult
    """
    cfg = config or GAConfig()
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = cfg.population
    cache: dict[Hashable, float] = {}
    n_eval = 0

    def score(genomes: list[G]) -> tuple[np.ndarray, list[Hashable]]:
        nonlocal n_eval
        keys = [problem.key(g) for g in genomes]
        out = np.empty(len(genomes), dtype=float)
        todo: list[int] = []
        seen: dict[Hashable, int] = {}
        for i, k in enumerate(keys):
            if k in cache:
                out[i] = cache[k]
            elif k in seen:
                continue
            else:
                seen[k] = i
                todo.append(i)
        if todo:
            vals = np.asarray(problem.fitness_many([genomes[i] for i in todo]), dtype=float)
            if vals.shape != (len(todo),):
                raise ParameterError(
                    f"fitness_many returned shape {vals.shape}, expected ({len(todo)},)"
                )
            n_eval += len(todo)
            for i, v in zip(todo, vals, strict=False):
                cache[keys[i]] = float(v) if math.isfinite(v) else -math.inf
        for i, k in enumerate(keys):
            out[i] = cache[k]
        return out, keys

    pop: list[G] = list(initial or [])[:n]
    while len(pop) < n:
        pop.append(problem.random_genome(rng))
    fit, keys = score(pop)

    history: list[Generation] = []
    best_i = int(np.argmax(fit))
    best, best_fit = pop[best_i], float(fit[best_i])
    stale = 0
    stopped = "generations"

    def record(gen: int) -> bool:
        finite = fit[np.isfinite(fit)]
        row = Generation(
            index=gen,
            best=float(fit.max()),
            mean=float(finite.mean()) if finite.size else -math.inf,
            saturation=saturation(keys),
            evaluations=n_eval,
        )
        history.append(row)
        return bool(callback(row)) if callback is not None else False

    stop = record(0)
    if cfg.target is not None and best_fit >= cfg.target:
        stopped = "target"
        stop = True
    for gen in range(1, cfg.generations + 1):
        if stop:
            break
        order = np.argsort(-fit, kind="stable")
        children: list[G] = [pop[i] for i in order[: cfg.elite]]
        n_child = n - len(children)
        n_pairs = (n_child + 1) // 2
        if cfg.selection == "roulette":
            parents = roulette_select(fit, 2 * n_pairs, rng)
        else:
            parents = tournament_select(fit, 2 * n_pairs, rng, cfg.tournament_size)
        for j in range(n_pairs):
            a, b = pop[parents[2 * j]], pop[parents[2 * j + 1]]
            if rng.random() < cfg.crossover_rate:
                c1, c2 = problem.crossover(a, b, rng)
            else:
                c1, c2 = a, b
            for c in (c1, c2):
                if len(children) >= n:
                    break
                if rng.random() < cfg.mutation_rate:
                    c = problem.mutate(c, rng, 1.0)
                children.append(problem.repair(c, rng))
        # Saturation control (Eq. 27): too many copies -> shake all but the best.
        ckeys = [problem.key(c) for c in children]
        if cfg.saturation < 1.0 and saturation(ckeys) > cfg.saturation:
            best_child = children[0] if cfg.elite else None
            start = 1 if cfg.elite else 0
            for i in range(start, len(children)):
                children[i] = problem.repair(
                    problem.mutate(children[i], rng, cfg.saturation_strength), rng
                )
            if best_child is not None:
                children[0] = best_child
        pop = children
        fit, keys = score(pop)
        gi = int(np.argmax(fit))
        if fit[gi] > best_fit:
            best, best_fit = pop[gi], float(fit[gi])
            stale = 0
        else:
            stale += 1
        stop = record(gen)
        if cfg.target is not None and best_fit >= cfg.target:
            stopped = "target"
            break
        if cfg.patience is not None and stale >= cfg.patience:
            stopped = "patience"
            break
        if stop:
            stopped = "callback"
    order = np.argsort(-fit, kind="stable")
    return GAResult(
        best=best,
        best_fitness=best_fit,
        population=[pop[i] for i in order],
        fitness=fit[order],
        history=history,
        evaluations=n_eval,
        stopped=stopped,
    )


# ----------------------------------------------------------------------------- operators


def one_point_crossover(
    a: np.ndarray, b: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Swap the tails of two 1-D genomes after a random cut (1 .. len-1)."""
    a = np.asarray(a)
    b = np.asarray(b)
    if a.shape != b.shape or a.ndim != 1:
        raise ParameterError("one-point crossover needs two 1-D genomes of equal length")
    if len(a) < 2:
        return a.copy(), b.copy()
    cut = int(rng.integers(1, len(a)))
    return np.concatenate([a[:cut], b[cut:]]), np.concatenate([b[:cut], a[cut:]])


def uniform_crossover(
    a: np.ndarray, b: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Each gene from either parent with probability 1/2."""
    a = np.asarray(a)
    b = np.asarray(b)
    m = rng.random(a.shape) < 0.5
    return np.where(m, a, b), np.where(m, b, a)


def blend_crossover(
    a: np.ndarray, b: np.ndarray, rng: np.random.Generator, alpha: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """BLX-alpha: each gene uniform in ``[lo - alpha d, hi + alpha d]``, d = |a - b|."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    d = hi - lo
    lo, hi = lo - alpha * d, hi + alpha * d
    return rng.uniform(lo, hi), rng.uniform(lo, hi)


def gaussian_mutation(
    x: np.ndarray,
    rng: np.random.Generator,
    sigma: float | np.ndarray = 0.1,
    rate: float = 1.0,
    strength: float = 1.0,
    low: float | np.ndarray | None = None,
    high: float | np.ndarray | None = None,
) -> np.ndarray:
    """Add N(0, (strength * sigma)^2) to each gene with probability ``rate`` (at least one
    gene changes), then clip to ``[low, high]`` when given."""
    x = np.asarray(x, dtype=float)
    m = rng.random(x.shape) < rate
    if not m.any():
        m.flat[int(rng.integers(0, x.size))] = True
    y = x + m * rng.normal(0.0, 1.0, x.shape) * (np.asarray(sigma) * strength)
    if low is not None or high is not None:
        y = np.clip(y, low, high)
    return y


def bit_flip_mutation(
    x: np.ndarray, rng: np.random.Generator, rate: float | None = None, strength: float = 1.0
) -> np.ndarray:
    """Flip each bit with probability ``strength * rate`` (default rate 1/len; at least
    one bit flips)."""
    x = np.asarray(x, dtype=bool)
    r = (1.0 / x.size if rate is None else rate) * strength
    m = rng.random(x.shape) < min(1.0, r)
    if not m.any():
        m.flat[int(rng.integers(0, x.size))] = True
    return x ^ m


# ----------------------------------------------------------------------------- problems


class RealVectorProblem(Problem[np.ndarray]):
    """A real-valued genome of fixed length with box bounds.

    Parameters
    ----------
    fitness_fn : callable
        ``fitness_fn(x) -> float`` for a ``(dim,)`` float vector (higher is better).
    dim : int
    low, high : float or (dim,) array
        Bounds of the initial uniform draw and of mutation clipping.
    sigma : float or (dim,) array
        Standard deviation of the gaussian mutation at strength 1.
    gene_rate : float or None
        Probability that a gene mutates (default 1/dim, at least one gene).
    crossover : {"blend", "one_point", "uniform"}
    alpha : float
        BLX-alpha parameter of the blend crossover.
    batch_fn : callable, optional
        ``batch_fn(X) -> (n,) array`` for an ``(n, dim)`` stack, used by
        :meth:`fitness_many` when given.
    """

    def __init__(
        self,
        fitness_fn: Callable[[np.ndarray], float],
        dim: int,
        low: float | np.ndarray = -1.0,
        high: float | np.ndarray = 1.0,
        sigma: float | np.ndarray = 0.1,
        gene_rate: float | None = None,
        crossover: str = "blend",
        alpha: float = 0.3,
        batch_fn: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        if dim < 1:
            raise ParameterError(f"dim must be >= 1, got {dim}")
        if crossover not in ("blend", "one_point", "uniform"):
            raise ParameterError(f"unknown crossover {crossover!r}")
        self.fitness_fn = fitness_fn
        self.dim = int(dim)
        self.low = low
        self.high = high
        self.sigma = sigma
        self.gene_rate = 1.0 / dim if gene_rate is None else gene_rate
        self.crossover_kind = crossover
        self.alpha = alpha
        self.batch_fn = batch_fn

    def random_genome(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.low, self.high, size=self.dim)

    def fitness(self, genome: np.ndarray) -> float:
        return float(self.fitness_fn(genome))

    def fitness_many(self, genomes: Sequence[np.ndarray]) -> np.ndarray:
        if self.batch_fn is not None:
            return np.asarray(self.batch_fn(np.stack(genomes)), dtype=float)
        return super().fitness_many(genomes)

    def crossover(self, a, b, rng):
        if self.crossover_kind == "blend":
            c1, c2 = blend_crossover(a, b, rng, self.alpha)
            return np.clip(c1, self.low, self.high), np.clip(c2, self.low, self.high)
        if self.crossover_kind == "one_point":
            return one_point_crossover(a, b, rng)
        return uniform_crossover(a, b, rng)

    def mutate(self, genome, rng, strength):
        return gaussian_mutation(
            genome, rng, self.sigma, self.gene_rate, strength, self.low, self.high
        )


class BitStringProblem(Problem[np.ndarray]):
    """A bit-string genome of fixed length (one-point crossover, bit-flip mutation).

    Parameters
    ----------
    fitness_fn : callable
        ``fitness_fn(bits) -> float`` for a ``(n_bits,)`` bool vector.
    n_bits : int
    rate : float or None
        Bit-flip probability at strength 1 (default 1 / n_bits).
    """

    def __init__(
        self, fitness_fn: Callable[[np.ndarray], float], n_bits: int, rate: float | None = None
    ) -> None:
        if n_bits < 1:
            raise ParameterError(f"n_bits must be >= 1, got {n_bits}")
        self.fitness_fn = fitness_fn
        self.n_bits = int(n_bits)
        self.rate = rate

    def random_genome(self, rng):
        return rng.random(self.n_bits) < 0.5

    def fitness(self, genome):
        return float(self.fitness_fn(genome))

    def crossover(self, a, b, rng):
        return one_point_crossover(a, b, rng)

    def mutate(self, genome, rng, strength):
        return bit_flip_mutation(genome, rng, self.rate, strength)
