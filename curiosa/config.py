"""The shipped configurations of the perception pipeline (spec §11): ``thesis``,
``default`` and ``robot`` (``default`` for objects anywhere in view).

``thesis``
    The algorithms as the thesis prints them, with the spec's corrections: segmentation
    compares a pixel with its neighbouring *pixel* (Algorithm 3), Eq. 5 as the spec
    decides it, extraction with t_S = 50 % of the maximal saliency and t_var = 20
    (0–255 scale), and the centre–surround feature evaluated at every pixel (of a
    320 x 240 image, the thesis's resolution; the grid scales with the image). M and D
    are brought to [0, 1] by their maximum over the image (dividing by the largest
    *possible* value instead, ``scaling="fixed"``, leaves M far below t_S: F = 0.10
    against 0.14 on 100 ECSSD images).
``default``
    Measured changes that make curiosa better on real data (see ``bench/results`` and
    the README; thesis-F on every 10th ECSSD image 0.14 -> 0.58): the global contrast
    is taken against the colour of the image's border (a background estimate) rather
    than the image mean; a centred Gaussian prior multiplies the map; segments lying
    mostly in the border frame are background; a pixel is compared with the running
    mean of the neighbouring *region* (no chaining through gradual changes); tiny
    regions are folded into their nearest neighbour; a segment is salient when its mean
    saliency exceeds a multiple of the map's mean (the field's adaptive threshold); the
    smooth centre–surround feature is evaluated on a coarse grid and interpolated. The
    fused map is also multiplied by a boundary-connectivity factor (the minimum barrier
    distance from the image border, FastMBD in siRGB on a 50-pixel grid) and its
    contrast enhanced by a sigmoid around its Otsu threshold (issue 3: train-split F
    0.625 -> 0.67, MAE 0.258 -> 0.17).

Functions take ``config="default"`` (or ``"thesis"``, or a :class:`PerceptionConfig`) and
keyword overrides of single parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

from .errors import ParameterError


@dataclass(frozen=True)
class PerceptionConfig:
    """Every parameter of saliency, segmentation and extraction.

    Attributes
    ----------
    bins : int
        Histogram bins per channel of the centre–surround feature (Eq. 4).
    eq5 : {"spec", "printed"}
        ``"spec"``: sigma(c) weights the chromatic term, as in Eq. 3 (the spec's decision);
        ``"printed"``: sigma(c) weights the intensity term, as Eq. 5 is printed.
    scaling : {"fixed", "max"}
        How M (0–255) and D (0–2) are brought to [0, 1] before Eq. 6: ``"fixed"`` divides
        by the largest possible value (255 and 2); ``"max"`` divides each by its maximum
        over the image.
    stride : int
        Grid step (pixels at 320 px long side; scaled with the image) at which the
        centre–surround feature is evaluated before bilinear interpolation; 1 = every
        pixel of a 320 x 240 image (the thesis's resolution), every 2nd at 640 x 480.
    surround : {"clip", "reflect"}
        Windows that cross the image border: ``"clip"`` counts only the pixels inside
        (thesis §3.3.2.2); ``"reflect"`` mirrors the image beyond its border.
    smooth : bool
        Apply the final Gaussian (3x3 at 320x240, scaled with the image).
    contrast : {"mean", "border"}
        Reference colour of the global contrast M: the image mean (Eq. 1–2) or the mean
        colour of the image's border frame (a background estimate).
    center_prior : float
        Sigma (fraction of each side) of a centred Gaussian multiplied into the final
        map; 0 = off. Photographs and a robot's gaze both tend to centre what matters.
    barrier : float
        Exponent of a boundary-connectivity factor multiplied into the final map (0 =
        off): the minimum barrier distance (FastMBD, Zhang et al. 2015) from the image
        border in siRGB, scaled to [0, 1] (see
        :func:`curiosa.saliency.boundary_connectivity`). Background reaches the border
        through regions of nearly constant colour; an object is fenced off by its
        outline.
    barrier_grid : int
        Long side (pixels) of the grid on which the barrier distance is computed.
    enhance : float
        Slope of a final contrast enhancement ``sigmoid(enhance (s - tau))`` around the
        map's Otsu threshold tau, min–max stretched (0 = off): a flatter background.
    delta, a, b, c : float
        Segmentation threshold (0–255 units of the hybrid distance) and the chromatic
        activation parameters of Eq. 7 (a <= b, all in [0, 1]).
    compare : {"pixel", "region"}
        What a pixel is compared with in Algorithm 3: the neighbouring pixel (thesis) or
        the running mean of the neighbouring region.
    merge : float
        Two neighbouring regions are merged (Algorithm 3) when their distance is below
        ``merge * delta``; 1 as in the thesis, smaller values leak less.
    min_size : float
        Regions smaller than this fraction of the image are merged into their nearest
        adjacent region after the raster pass (0 = off).
    grey_chroma : float
        Segmentation: when both colours compared lie closer than this to the grey axis
        (chromatic distance in siRGB angle units, 0–255 for 90°), the chromatic
        activation alpha of Eq. 7 is scaled down in proportion, so intensity decides
        between near-grey colours, whose chromaticity is noise (0 = off: the thesis's
        alpha, a function of intensity only).
    threshold : {"absolute", "adaptive"}
        ``"absolute"``: keep a segment if its mean saliency > ``t_s`` (fraction of the
        maximal saliency, Eq. 11); ``"adaptive"``: if it is > ``t_s`` times the mean of
        the saliency map.
    t_s : float
        Mean-saliency threshold (see ``threshold``).
    t_var : float
        Saliency-variance threshold on the 0–255 scale (Eq. 11); 0 disables it.
    min_area : float
        Smallest object, as a fraction of the image area.
    border_cut : float
        A segment with more than this fraction of its pixels in the image's border
        frame (5 % of the short side) is background; 1 = off.
    split : float
        0 = off; > 1: a connected component of kept segments is split into the objects
        it joins: its segment threshold is raised from its least salient segment in
        steps of this factor, and where two or more parts larger than ``min_area`` stand
        apart, its pixels are shared out to the nearest part (each part split in turn).
    compact : float
        0 = off; > 0: a fragment whose solidity (area over convex-hull area) is below
        ``compact_solidity`` is opened by a disk of radius ``compact`` x sqrt(area), and
        each compact core left (larger than ``min_area``) becomes a fragment of the
        whole segments it holds most of. What a thin bridge holds to an object (a
        salient stretch of a textured table under it) falls away.
    compact_solidity : float
        Solidity (0–1] below which ``compact`` applies.
    compact_keep : float
        When the opening leaves one core holding at least this share (0–1] of the
        fragment's pixels, it only trimmed the fragment's rim, and the fragment stays
        whole; 1 = only when nothing was trimmed.
    rescan : int
        Looks after the first (0 = one look, as in the thesis; at most 5; needs
        ``threshold="adaptive"``). Each look inhibits the segments selected so far and
        applies the threshold again to the rest (t_s times the mean saliency of what is
        left; the border cut as before), as attention models inhibit a fixated region to
        find the next. The grown selection's fragments that are not an earlier fragment
        found again (IoU > 0.5, ``extraction.RESCAN_SAME``) are added, so a second
        object that a photograph's own subject outshines is found too.
    """

    bins: int = 8
    eq5: str = "printed"
    scaling: str = "max"
    stride: int = 4
    surround: str = "reflect"
    smooth: bool = True
    contrast: str = "border"
    center_prior: float = 0.25
    barrier: float = 1.0
    barrier_grid: int = 64
    enhance: float = 20.0
    delta: float = 12.0
    a: float = 0.0
    b: float = 0.25
    c: float = 0.85
    compare: str = "region"
    merge: float = 1.0
    min_size: float = 0.0005
    grey_chroma: float = 8.0
    threshold: str = "adaptive"
    t_s: float = 1.25
    t_var: float = 0.0
    min_area: float = 0.01
    border_cut: float = 0.2
    split: float = 0.0
    compact: float = 0.0
    compact_solidity: float = 0.75
    compact_keep: float = 1.0
    rescan: int = 0

    def __post_init__(self) -> None:
        checks = {
            "bins": 2 <= self.bins <= 256,
            "eq5": self.eq5 in ("spec", "printed"),
            "scaling": self.scaling in ("fixed", "max"),
            "stride": self.stride >= 1,
            "surround": self.surround in ("clip", "reflect"),
            "delta": self.delta > 0,
            "a": 0.0 <= self.a <= 1.0,
            "b": 0.0 <= self.b <= 1.0,
            "c": 0.0 <= self.c <= 1.0,
            "compare": self.compare in ("pixel", "region"),
            "merge": 0.0 <= self.merge <= 1.0,
            "min_size": 0.0 <= self.min_size < 1.0,
            "grey_chroma": self.grey_chroma >= 0,
            "threshold": self.threshold in ("absolute", "adaptive"),
            "t_s": self.t_s >= 0,
            "t_var": self.t_var >= 0,
            "min_area": 0.0 <= self.min_area < 1.0,
            "contrast": self.contrast in ("mean", "border"),
            "center_prior": self.center_prior >= 0,
            "barrier": self.barrier >= 0,
            "barrier_grid": self.barrier_grid >= 3,
            "enhance": self.enhance >= 0,
            "border_cut": 0.0 < self.border_cut <= 1.0,
            "split": self.split == 0.0 or self.split > 1.0,
            "compact": 0.0 <= self.compact < 0.5,
            "compact_solidity": 0.0 < self.compact_solidity <= 1.0,
            "compact_keep": 0.0 < self.compact_keep <= 1.0,
            "rescan": isinstance(self.rescan, int) and not isinstance(self.rescan, bool)
            and 0 <= self.rescan <= 5,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            k = bad[0]
            raise ParameterError(f"invalid value for {k}: {getattr(self, k)!r}")
        if self.rescan and self.threshold != "adaptive":
            # an absolute threshold would select nothing new on a second look
            raise ParameterError("rescan needs threshold='adaptive' (a look thresholds the "
                                 "rest against its own mean saliency)")


THESIS = PerceptionConfig(
    bins=16,
    eq5="spec",
    scaling="max",
    stride=1,
    surround="clip",
    smooth=True,
    contrast="mean",
    center_prior=0.0,
    barrier=0.0,
    enhance=0.0,
    delta=20.0,
    a=0.1,
    b=0.4,
    c=0.8,
    compare="pixel",
    min_size=0.0,
    grey_chroma=0.0,
    threshold="absolute",
    t_s=0.5,
    t_var=20.0,
    min_area=0.01,
    border_cut=1.0,
)
DEFAULT = PerceptionConfig()
#: ``default`` for a camera whose objects may be anywhere in the frame (a robot looking
#: around): no centre prior, windows clipped at the border as in the thesis, and the
#: threshold retuned; on composited COIL-100 scenes (``curiosa bench objects``) it
#: extracts the presented object in 39 % of the learning images against 6 % for the
#: session-1 ``default``.
#: The boundary-connectivity factor, the contrast enhancement and delta = 12 were tuned
#: together for ``default`` on photographs (issue 3); ``robot`` keeps the map and the
#: segmentation it was measured with.
ROBOT = replace(
    DEFAULT, center_prior=0.0, surround="clip", t_s=1.1, barrier=0.0, enhance=0.0, delta=15.0,
    grey_chroma=0.0,
)
#: ``robot`` with the boundary-connectivity factor and the contrast enhancement of
#: ``default``, and components that join several objects split (``split``, issue 4). Its
#: map separates objects well enough for the split to pay off, and with the split a lower
#: threshold (t_S = 1.0) no longer merges neighbours. On the learning scenes of seeds 11,
#: 13, 21 (not the bench's seed 0) it extracts the presented object (IoU >= 0.5) in
#: 58.3 / 61.4 / 66.7 % of the images, against 51.7 / 50.6 / 57.5 % without the split
#: (t_S = 1.2) and 41.4 / 47.5 / 49.7 % for ``robot``; fragments in the right group
#: 89.5 / 93.7 / 93.8 % against 91.4 / 93.4 / 97.6 % and 91.3 / 94.2 / 94.4 %. On the flat
#: ``robot`` map the split gains only ~1 point of extraction (and ~0.5 of right group
#: lost), so ``robot`` does not split. These figures were measured with the grey-aware
#: segmentation of ``default`` (``grey_chroma = 8``), which ``robot-mbd`` keeps; on the
#: bench's seed 0 (``curiosa bench objects``) it is the configuration the bench uses.
#: Since session 22 it takes a second look (``rescan=1``): on the COIL composites (108
#: views) the presented object is extracted in 59.0 / 69.7 % of the learning images on
#: seeds 0 / 1 against 48.6 / 63.0 % (chosen on seeds 11 and 13: 67.5 / 67.6 % against
#: 59.6 / 57.5 %). It costs time: over 300 frames of seed 11 in one process, each frame
#: through both in turn, extraction took 32.1 against 10.3 ms per frame and grouping 16.2
#: against 7.2 ms in session 22 (more fragments, more groups); most of it is the split of
#: the large components the second look selects. Since session 24 the split finds its
#: first level on the segment graph (17 % less CPU per frame, the same fragments) and the
#: grouping compares colours only where the other classifiers accept (11 times less).
ROBOT_MBD = replace(ROBOT, barrier=1.5, enhance=20.0, t_s=1.0, split=1.15, grey_chroma=8.0,
                    rescan=1)
#: ``default`` for a robot looking at objects on a table (the simulator's world, and
#: ``learn-objects --sim``): a fragment that sprawls (solidity below 0.75) is cut to its
#: compact cores. A salient stretch of a textured table cloth, or an object's shadow,
#: then no longer joins the object's fragment. Objects one can pick up are compact; the
#: salient things of photographs often are not (people, animals), which is why
#: ``default`` does not do it: on ECSSD's training split it lowers the thesis F from 0.687
#: to 0.643. Tuned on the simulator's seeds 2 and 3, not the benchmark's 0 and 1.
TABLETOP = replace(DEFAULT, compact=0.25)
CONFIGS: dict[str, PerceptionConfig] = {
    "thesis": THESIS, "default": DEFAULT, "robot": ROBOT, "robot-mbd": ROBOT_MBD,
    "tabletop": TABLETOP,
}
_FIELDS = {f.name for f in fields(PerceptionConfig)}


def resolve_config(
    config: str | PerceptionConfig = "default", **overrides: Any
) -> PerceptionConfig:
    """Return the named (or given) configuration with ``overrides`` applied.

    Raises ParameterError for an unknown configuration name or parameter.
    """
    if isinstance(config, PerceptionConfig):
        base = config
    elif isinstance(config, str) and config in CONFIGS:
        base = CONFIGS[config]
    else:
        raise ParameterError(f"unknown configuration {config!r}; choose one of {sorted(CONFIGS)}")
    unknown = set(overrides) - _FIELDS
    if unknown:
        raise ParameterError(f"unknown parameter(s) {sorted(unknown)}; known: {sorted(_FIELDS)}")
    clean = {k: v for k, v in overrides.items() if v is not None}
    return replace(base, **clean) if clean else base
