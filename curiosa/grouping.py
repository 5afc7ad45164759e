"""Incremental grouping of fragments into objects (thesis §3.5.1, Algorithm 1; spec §7).

Fragments cut out of successive images are grouped on-line and without labels. Four weak
classifiers, each with few false negatives, compare a fragment ``F`` with a group ``G``;
``F`` may join ``G`` only if all four accept:

=============  =============================================================  =========
classifier     measure ``c``                                                  accept if
=============  =============================================================  =========
area           ``max(A_G, A_F) / min(A_G, A_F)``                              ``< 10``
aspect         ``|log(w_G / h_G) - log(w_F / h_F)|``                          ``< 0.3``
chromaticity   ``1 - sum(min(H_G, H_F))`` over 32 x 32 (phi, theta) bins      ``< 0.35``
texture        ``|U_G - U_F|``, ``U = sum_j h_l(j)^2`` over a 32-bin l hist.  ``< 0.02``
=============  =============================================================  =========

The printed chromaticity formula is garbled; the spec's histogram-intersection distance is
used (0 for identical normalised histograms, 1 for disjoint ones). Histograms are taken
over the fragment's mask only, so the painted-out background never counts.

Decisions where the thesis is silent (all documented here, all configurable):

* **Group summary** (the ``G`` of the table) is a running summary of the members:
  ``A_G`` the *median* member area, ``log(w_G / h_G)`` the *median* member log-aspect
  (medians resist the odd bad extraction), ``H_G`` the *running mean* of the members'
  normalised chromaticity histograms (itself normalised), and ``U_G`` the *mean* of the
  members' uniformities (the uniformity of a mean histogram would drift low as views mix).
* **Distance** between ``F`` and a group that accepts it: Euclidean over the four measures,
  each normalised by its threshold so that every classifier's boundary sits at 1 and none
  dominates through its units: ``sqrt((log c1 / log t_area)^2 + (c2 / t_aspect)^2 +
  (c3 / t_chroma)^2 + (c4 / t_uniformity)^2)``. The area ratio enters through its log so
  that halving and doubling weigh the same.
* **One fragment per group per image.** The fragments of one image are assigned jointly
  and greedily: the (fragment, accepting group) pair with the smallest distance is fixed
  first, then the next among the remaining fragments and groups, and so on; a fragment
  left with no accepting free group founds a new group. (Processing the fragments one by
  one in saliency order gives the same result whenever no two fragments of an image
  compete for one group; when they do, the closer one wins rather than the first.)
  Groups founded by an image cannot take other fragments of that image.
* Algorithm 1's "select the most populated group" is :meth:`FragmentGrouper.largest`; the
  learning loop trains a detector for every group reaching ``min_members``.
* **Linking groups** (:func:`link_groups`, not in the thesis): the four classifiers split
  one object's views into several groups (6.9 per object on the simulator bench). A
  group's keypoint detector that fires on another group's fragments links the two when
  their colours are close as well; the linked groups, merged (:func:`merge_groups`),
  train one cascade per object rather than one per view.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .color import to_sirgb
from .errors import ParameterError

__all__ = [
    "Descriptor",
    "FragmentGrouper",
    "Group",
    "Member",
    "chroma_distance",
    "describe",
    "describe_crop",
    "group_links",
    "grouper_for",
    "link_groups",
    "measures",
    "merge_groups",
]

_MEASURES = ("area", "aspect", "chromaticity", "uniformity")


@dataclass
class Descriptor:
    """What the four weak classifiers see of one fragment.

    Attributes
    ----------
    area : float
        Number of object pixels.
    width, height : int
        Bounding-box size in pixels.
    chroma : (bins, bins) float32 ndarray
        Normalised 2-D histogram of (phi, theta) over the object pixels (rows: phi).
    lhist : (bins,) float32 ndarray
        Normalised histogram of the siRGB intensity l over the object pixels.
    """

    area: float
    width: int
    height: int
    chroma: np.ndarray
    lhist: np.ndarray

    @property
    def log_aspect(self) -> float:
        """``log(width / height)``."""
        return math.log(max(self.width, 1) / max(self.height, 1))

    @property
    def uniformity(self) -> float:
        """Texture uniformity ``U = sum_j h_l(j)^2`` (Eq. 16), in (0, 1]."""
        return float(np.dot(self.lhist, self.lhist))

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Arrays for storage (see :meth:`from_arrays`)."""
        return {
            "shape": np.array([self.area, self.width, self.height], np.float64),
            "chroma": self.chroma.astype(np.float32),
            "lhist": self.lhist.astype(np.float32),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> Descriptor:
        """Inverse of :meth:`to_arrays`."""
        a, w, h = (float(v) for v in arrays["shape"])
        return cls(a, int(w), int(h), np.asarray(arrays["chroma"], np.float32),
                   np.asarray(arrays["lhist"], np.float32))


def _hist_index(v: np.ndarray, bins: int) -> np.ndarray:
    # Channels are in [0, 255]; 255 falls in the last bin.
    return np.minimum((v * (bins / 256.0)).astype(np.int64), bins - 1)


def describe_crop(crop: np.ndarray, mask: np.ndarray | None = None, bins: int = 32) -> Descriptor:
    """Descriptor of an object given as an RGB crop and its mask.

    Parameters
    ----------
    crop : (h, w, 3) uint8 ndarray
        RGB pixels of the object's bounding box.
    mask : (h, w) bool ndarray, optional
        Object pixels; all pixels when omitted.
    bins : int
        Histogram bins per channel (the thesis uses 32).

    Returns
    -------
    Descriptor
    """
    crop = np.asarray(crop)
    if crop.ndim != 3 or crop.shape[2] != 3 or crop.dtype != np.uint8:
        raise ParameterError(f"crop must be (h, w, 3) uint8, got {crop.shape} {crop.dtype}")
    h, w = crop.shape[:2]
    if mask is None:
        mask = np.ones((h, w), bool)
    mask = np.asarray(mask, bool)
    if mask.shape != (h, w):
        raise ParameterError(f"mask shape {mask.shape} does not match crop {(h, w)}")
    n = int(mask.sum())
    if n == 0:
        raise ParameterError("the fragment's mask is empty")
    theta, phi, lum = to_sirgb(np.ascontiguousarray(crop))
    ti = _hist_index(theta[mask], bins)
    pi = _hist_index(phi[mask], bins)
    li = _hist_index(lum[mask], bins)
    chroma = np.bincount(pi * bins + ti, minlength=bins * bins).astype(np.float32)
    chroma = (chroma / n).reshape(bins, bins)
    lhist = np.bincount(li, minlength=bins).astype(np.float32) / n
    return Descriptor(float(n), int(w), int(h), chroma, lhist)


def describe(fragment, bins: int = 32) -> Descriptor:
    """Descriptor of a :class:`curiosa.Fragment` (its mask, within its bounding box)."""
    return describe_crop(fragment.crop(masked=False), fragment.crop_mask(), bins)


@dataclass
class Member:
    """One fragment inside a group.

    Attributes
    ----------
    descriptor : Descriptor
    image_id : str
        The image the fragment came from.
    crop, mask : ndarray or None
        The fragment's RGB bounding-box crop (unmasked) and its (h, w) bool mask, kept
        for training detectors; None when the grouper was restored from storage without
        pixels.
    bbox : tuple of int or None
        ``(x, y, w, h)`` in the source image.
    key : int or None
        Caller's identifier (e.g. the fragment's row id in :mod:`curiosa.memory`).
    """

    descriptor: Descriptor
    image_id: str
    crop: np.ndarray | None = field(default=None, repr=False)
    mask: np.ndarray | None = field(default=None, repr=False)
    bbox: tuple[int, int, int, int] | None = None
    key: int | None = None


@dataclass
class Group:
    """A group of fragments believed to show the same object, and its running summary.

    Attributes
    ----------
    id : int
    members : list of Member
    image_ids : set of str
        Images that already gave this group a fragment.
    """

    id: int
    members: list[Member] = field(default_factory=list)
    image_ids: set[str] = field(default_factory=set)
    _chroma_sum: np.ndarray | None = field(default=None, repr=False)
    _u_sum: float = 0.0
    _cache: dict = field(default_factory=dict, repr=False)
    #: the owning grouper's set of changed groups (see FragmentGrouper._refresh_summaries)
    _changed: set | None = field(default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.members)

    def add(self, member: Member) -> None:
        """Append a member and update the running summary."""
        d = member.descriptor
        self.members.append(member)
        self.image_ids.add(member.image_id)
        c = d.chroma.astype(np.float64)
        self._chroma_sum = c.copy() if self._chroma_sum is None else self._chroma_sum + c
        self._u_sum += d.uniformity
        self._cache.clear()
        if self._changed is not None:
            self._changed.add(self.id)

    @property
    def area(self) -> float:
        """Median member area."""
        if "area" not in self._cache:
            self._cache["area"] = float(np.median([m.descriptor.area for m in self.members]))
        return self._cache["area"]

    @property
    def log_aspect(self) -> float:
        """Median member ``log(w / h)``."""
        if "aspect" not in self._cache:
            self._cache["aspect"] = float(
                np.median([m.descriptor.log_aspect for m in self.members]))
        return self._cache["aspect"]

    @property
    def chroma(self) -> np.ndarray:
        """Running mean of the members' normalised (phi, theta) histograms."""
        if "chroma" not in self._cache:
            self._cache["chroma"] = (self._chroma_sum / len(self.members)).astype(np.float32)
        return self._cache["chroma"]

    @property
    def uniformity(self) -> float:
        """Mean of the members' texture uniformities."""
        return self._u_sum / len(self.members)


def chroma_distance(hist: np.ndarray, others: np.ndarray) -> np.ndarray:
    """Histogram-intersection distance ``1 - sum(min(H_1, H_2))`` of chromaticity
    histograms (the chromaticity classifier's measure).

    Parameters
    ----------
    hist : (bins, bins) array
        One normalised chromaticity histogram.
    others : (bins, bins) or (G, bins, bins) array
        One or ``G`` histograms to compare it with.

    Returns
    -------
    (G,) float64 ndarray in [0, 1]
    """
    h = np.asarray(hist, np.float32).reshape(1, -1)
    o = np.asarray(others, np.float32).reshape(-1, h.shape[1])
    return np.maximum(1.0 - np.minimum(o, h).sum(axis=1, dtype=np.float64), 0.0)


def measures(desc: Descriptor, area, log_aspect, chroma, uniformity) -> np.ndarray:
    """The four classifier measures of a fragment against one or many group summaries.

    Parameters
    ----------
    desc : Descriptor
        The fragment.
    area, log_aspect, uniformity : float or (G,) array
        Group summaries.
    chroma : (bins, bins) or (G, bins, bins) array
        Group chromaticity histograms.

    Returns
    -------
    (G, 4) float64 ndarray (or (4,) for one group)
        Columns: area ratio ``c1`` (>= 1), aspect difference ``c2``, chromaticity
        histogram-intersection distance ``c3``, uniformity difference ``c4``.
    """
    area = np.asarray(area, np.float64)
    single = area.ndim == 0
    area = np.atleast_1d(area)
    chroma = np.asarray(chroma, np.float32).reshape(len(area), -1)
    a_f = max(desc.area, 1.0)
    c1 = np.maximum(area, a_f) / np.maximum(np.minimum(area, a_f), 1.0)
    c2 = np.abs(np.atleast_1d(log_aspect) - desc.log_aspect)
    c3 = chroma_distance(desc.chroma, chroma)
    c4 = np.abs(np.atleast_1d(uniformity) - desc.uniformity)
    out = np.stack([c1, c2, c3, c4], axis=1)
    return out[0] if single else out


class FragmentGrouper:
    """On-line, unsupervised grouping of fragments (Algorithm 1), scikit-learn style.

    Parameters
    ----------
    t_area : float, default 10
        Largest accepted area ratio (> 1).
    t_aspect : float, default 0.3
        Largest accepted ``|log aspect|`` difference.
    t_chroma : float, default 0.35
        Largest accepted chromaticity histogram-intersection distance, in (0, 1].
    t_uniformity : float, default 0.02
        Largest accepted texture-uniformity difference.
    bins : int, default 32
        Histogram bins (chromaticity: bins x bins; intensity: bins).
    keep_pixels : bool, default True
        Keep each member's crop and mask (needed to train detectors from the groups).

    Attributes
    ----------
    groups_ : list of Group
        In creation order; ``groups_[k].id`` need not equal ``k`` after a restore.
    n_images_ : int
        Images seen by :meth:`partial_fit`.

    Examples
    --------
    >>> g = FragmentGrouper()
    >>> ids = g.partial_fit(fragments_of_image_1, "img1")  # doctest: +SKIP
    """

    def __init__(
        self,
        t_area: float = 10.0,
        t_aspect: float = 0.3,
        t_chroma: float = 0.35,
        t_uniformity: float = 0.02,
        bins: int = 32,
        keep_pixels: bool = True,
    ) -> None:
        if not t_area > 1.0:
            raise ParameterError(f"t_area must be > 1, got {t_area!r}")
        for name, v in (("t_aspect", t_aspect), ("t_uniformity", t_uniformity)):
            if not v > 0:
                raise ParameterError(f"{name} must be > 0, got {v!r}")
        if not 0.0 < t_chroma <= 1.0:
            raise ParameterError(f"t_chroma must be in (0, 1], got {t_chroma!r}")
        if not (isinstance(bins, int | np.integer) and 2 <= bins <= 256):
            raise ParameterError(f"bins must be an int in [2, 256], got {bins!r}")
        self.t_area = float(t_area)
        self.t_aspect = float(t_aspect)
        self.t_chroma = float(t_chroma)
        self.t_uniformity = float(t_uniformity)
        self.bins = int(bins)
        self.keep_pixels = bool(keep_pixels)
        self.groups_: list[Group] = []
        self.n_images_ = 0
        self._by_id: dict[int, Group] = {}
        self._next_id = 0
        self._summary: dict | None = None  # the groups' summaries as arrays (_refresh_summaries)
        self._changed: set[int] = set()  # ids of groups added to since (Group.add says)
        self._row_of: dict[int, int] = {}  # group id -> its place in groups_
        self._rows_of_image: dict[str, list[int]] = {}  # image id -> groups holding it

    # -- parameters -----------------------------------------------------------------
    def get_params(self) -> dict:
        """Constructor parameters (JSON-ready)."""
        return {
            "t_area": self.t_area,
            "t_aspect": self.t_aspect,
            "t_chroma": self.t_chroma,
            "t_uniformity": self.t_uniformity,
            "bins": self.bins,
            "keep_pixels": self.keep_pixels,
        }

    @property
    def thresholds(self) -> np.ndarray:
        """``[t_area, t_aspect, t_chroma, t_uniformity]``."""
        return np.array([self.t_area, self.t_aspect, self.t_chroma, self.t_uniformity])

    # -- core -----------------------------------------------------------------------
    def group(self, group_id: int) -> Group:
        """The group with this id (KeyError if none)."""
        return self._by_id[group_id]

    def groups_in_order(self, group_ids: Iterable[int]) -> list[Group]:
        """The groups with these ids (each once) in the order of ``groups_``."""
        rows = sorted({self._row_of[int(g)] for g in group_ids})
        return [self.groups_[r] for r in rows]

    def _refresh_summaries(self):
        """Bring the groups' summary arrays and the image index (which groups hold a
        fragment of each image) up to date, and return the summaries: area (G,), log
        aspect (G,), chromaticity histogram (G, bins * bins) float32 and uniformity (G,).

        Kept between calls; only the rows of groups that are new or were added to since
        (each group tells its grouper, :meth:`Group.add`) are recomputed, so an image
        costs what changed, not a pass over thousands of groups: restacking their 32 x 32
        histograms for every image cost more than comparing them.
        """
        gs = self.groups_
        ng, nb = len(gs), self.bins * self.bins
        s = self._summary
        if s is None or s["count"].size < ng:
            cap = max(64, 2 * ng)
            grown = {"count": np.zeros(cap, np.int64), "area": np.zeros(cap),
                     "aspect": np.zeros(cap), "chroma": np.zeros((cap, nb), np.float32),
                     "uniformity": np.zeros(cap)}
            grown["rows"] = 0 if s is None else s.pop("rows")  # rows summarised so far
            for k, v in (s or {}).items():
                grown[k][: v.shape[0]] = v
            s = self._summary = grown
        stale = set(range(s["rows"], ng)) | {self._row_of[i] for i in self._changed}
        self._changed.clear()
        s["rows"] = ng
        for j in sorted(stale):
            g = gs[j]
            for m in g.members[s["count"][j]:]:
                self._rows_of_image.setdefault(m.image_id, []).append(j)
            s["area"][j], s["aspect"][j] = g.area, g.log_aspect
            s["chroma"][j] = g.chroma.reshape(-1)
            s["uniformity"][j] = g.uniformity
            s["count"][j] = len(g.members)
        return s["area"][:ng], s["aspect"][:ng], s["chroma"][:ng], s["uniformity"][:ng]

    def _check_bins(self, d: Descriptor) -> None:
        if d.chroma.shape != (self.bins, self.bins):
            raise ParameterError(
                f"descriptor has {d.chroma.shape} chromaticity bins; grouper uses "
                f"{self.bins}"
            )

    def _distances(self, descriptors: Sequence[Descriptor]) -> np.ndarray:
        """:meth:`match`'s ``dist`` alone, the same values: the chromaticity measure, the
        costly one, is taken only against the groups the other three classifiers accept
        (with t_area 2 a small share of them)."""
        n, ng = len(descriptors), len(self.groups_)
        dist = np.full((n, ng), np.inf)
        area, asp, chroma, unif = self._refresh_summaries()  # always: partial_fit reads its index
        if ng == 0 or n == 0:
            return dist
        for i, d in enumerate(descriptors):
            self._check_bins(d)
            a_f = max(d.area, 1.0)
            c1 = np.maximum(area, a_f) / np.maximum(np.minimum(area, a_f), 1.0)
            c2 = np.abs(asp - d.log_aspect)
            c4 = np.abs(unif - d.uniformity)
            cand = np.flatnonzero((c1 < self.t_area) & (c2 < self.t_aspect)
                                  & (c4 < self.t_uniformity))
            if cand.size == 0:
                continue
            c3 = chroma_distance(d.chroma, chroma[cand])
            ok = c3 < self.t_chroma
            cand = cand[ok]
            norm = np.stack([np.log(c1[cand]) / math.log(self.t_area),
                             c2[cand] / self.t_aspect, c3[ok] / self.t_chroma,
                             c4[cand] / self.t_uniformity], axis=1)
            dist[i, cand] = np.sqrt((norm**2).sum(axis=1))
        return dist

    def match(self, descriptors: Sequence[Descriptor]) -> tuple[np.ndarray, np.ndarray]:
        """Measures of each descriptor against each group, and who accepts whom.

        Returns
        -------
        dist : (n, G) float64
            Normalised Euclidean distance (see the module docs); ``inf`` where the four
            classifiers do not all accept.
        meas : (n, G, 4) float64
            The raw measures ``c1 .. c4``.
        """
        n, ng = len(descriptors), len(self.groups_)
        meas = np.zeros((n, ng, 4))
        dist = np.full((n, ng), np.inf)
        if ng == 0 or n == 0:
            return dist, meas
        area, asp, chroma, unif = self._refresh_summaries()
        t = self.thresholds
        for i, d in enumerate(descriptors):
            self._check_bins(d)
            meas[i] = measures(d, area, asp, chroma, unif)
        ok = (meas < t).all(axis=2)
        norm = np.stack(
            [
                np.log(meas[..., 0]) / math.log(self.t_area),
                meas[..., 1] / self.t_aspect,
                meas[..., 2] / self.t_chroma,
                meas[..., 3] / self.t_uniformity,
            ],
            axis=2,
        )
        dist[ok] = np.sqrt((norm**2).sum(axis=2))[ok]
        return dist, meas

    def _descriptor(self, item) -> tuple[Descriptor, np.ndarray | None, np.ndarray | None, tuple]:
        if isinstance(item, Descriptor):
            return item, None, None, None
        if isinstance(item, tuple) and len(item) == 2:  # (crop, mask)
            crop, mask = item
            return describe_crop(crop, mask, self.bins), crop, mask, None
        d = describe(item, self.bins)  # a Fragment
        crop = mask = None
        if self.keep_pixels:
            crop, mask = item.crop(masked=False), item.crop_mask()
        return d, crop, mask, tuple(int(v) for v in item.bbox)

    def partial_fit(
        self, fragments: Iterable, image_id=None, keys: Sequence | None = None
    ) -> list[int]:
        """Group the fragments of one image (Algorithm 1) and update the groups.

        Parameters
        ----------
        fragments : iterable of Fragment, Descriptor or (crop, mask) tuples
            The salient objects extracted from one image.
        image_id : hashable, optional
            Identifier of the image (converted to str); a new one per call by default.
            Two calls with the same id count as the same image (one fragment per group).
        keys : sequence, optional
            Caller identifiers stored on the members (``Member.key``), one per fragment.

        Returns
        -------
        list of int
            The group id given to each fragment, in input order.
        """
        items = [self._descriptor(f) for f in fragments]
        if keys is not None and len(keys) != len(items):
            raise ParameterError(f"{len(keys)} keys for {len(items)} fragments")
        image_id = f"#{self.n_images_}" if image_id is None else str(image_id)
        self.n_images_ += 1
        dist = self._distances([it[0] for it in items])  # (summaries brought up to date)
        # groups that already hold a fragment of this image are closed to it
        dist[:, self._rows_of_image.get(image_id, [])] = np.inf
        assigned: list[int | None] = [None] * len(items)
        while dist.size and np.isfinite(dist).any():
            i, j = np.unravel_index(int(np.argmin(dist)), dist.shape)
            assigned[i] = self.groups_[j].id
            dist[i, :] = np.inf
            dist[:, j] = np.inf
        out: list[int] = []
        for i, (d, crop, mask, bbox) in enumerate(items):
            gid = assigned[i]
            if gid is None:
                gid = self._new_group().id
            member = Member(d, image_id, crop if self.keep_pixels else None,
                            mask if self.keep_pixels else None, bbox,
                            None if keys is None else keys[i])
            self._by_id[gid].add(member)
            out.append(gid)
        return out

    def fit(self, sequence: Iterable) -> FragmentGrouper:
        """Group a whole sequence: an iterable of ``fragments`` lists or
        ``(fragments, image_id)`` pairs, in order."""
        for item in sequence:
            if isinstance(item, tuple) and len(item) == 2 and not isinstance(item[0], Descriptor):
                self.partial_fit(item[0], item[1])
            else:
                self.partial_fit(item)
        return self

    def predict(self, fragments: Iterable) -> list[int]:
        """Nearest accepting group of each fragment without changing anything (-1: none)."""
        descs = [self._descriptor(f)[0] for f in fragments]
        dist = self._distances(descs)
        out = []
        for i in range(len(descs)):
            j = int(np.argmin(dist[i])) if dist.shape[1] else -1
            out.append(self.groups_[j].id if j >= 0 and np.isfinite(dist[i, j]) else -1)
        return out

    def _new_group(self, gid: int | None = None) -> Group:
        if gid is None:
            gid = self._next_id
        if gid in self._by_id:
            raise ParameterError(f"group {gid} exists already")
        g = Group(gid, _changed=self._changed)
        self._row_of[gid] = len(self.groups_)
        self.groups_.append(g)
        self._by_id[gid] = g
        self._next_id = max(self._next_id, gid + 1)
        return g

    def restore_member(self, group_id: int, member: Member) -> None:
        """Put a stored member back into group ``group_id`` (created if needed), without
        any classification: used to rebuild a grouper from :mod:`curiosa.memory`."""
        g = self._by_id.get(group_id)
        if g is None:  # (not `or`: a group without members is falsy)
            g = self._new_group(group_id)
        g.add(member)

    def largest(self) -> Group | None:
        """The most populated group (Algorithm 1's learning set), None when empty."""
        return max(self.groups_, key=len, default=None)

    def groups_with(self, min_members: int) -> list[Group]:
        """Groups holding at least ``min_members`` fragments, largest first."""
        return sorted((g for g in self.groups_ if len(g) >= min_members), key=len, reverse=True)

    def __len__(self) -> int:
        return len(self.groups_)

    def __repr__(self) -> str:
        p = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"FragmentGrouper({p}) with {len(self.groups_)} group(s)"


#: The grouping thresholds that go with a perception configuration where they are not
#: the thesis's. ``robot-mbd`` sees objects among the pieces of a cluttered photograph.
#:
#: * ``t_chroma`` 0.25 (thesis 0.35): at 0.35 groups founded early by such clutter become
#:   catch-alls, their mean histogram mixed from many members, that take in objects. On
#:   the COIL composites (``bench objects``, 108 views, one look, session 22), 0.25 puts
#:   94.1 / 97.8 % of the fragments in the right group on seeds 0 / 1 against 86.2 /
#:   91.6 %, and SIFT finds 45.6 / 67.8 % of the held-out views against 43.9 / 58.3 %.
#:   Chosen on seeds 11 and 13 with the second look (``rescan``): 0.2 put 96.8 / 96.4 % in
#:   the right group against 93.1 / 92.9 %, but SIFT found 51.7 / 61.7 % against 58.3 /
#:   62.2 %.
#: * ``t_area`` 2 (thesis 10, session 23): most fragments left in a wrong group share it
#:   with partial cut-outs of the same object, smaller than the whole views, which outvote
#:   them. Areas within a factor of 2 of the group's keep the parts apart: on seeds 11 /
#:   13, 96.8 / 95.7 % in the right group against 93.1 / 92.9 %, SIFT 57.8 / 61.7 %
#:   against 58.3 / 62.2 % at 0.04 / 0.13 % false positives against 0.20 / 0.13 %.
#:
#: The simulator's ``tabletop`` keeps the thesis's thresholds: its groups are already
#: 97.9 / 96.6 % right, and its objects' areas change with their distance
#: (docs/objects.md).
GROUPER_FOR_CONFIG: dict[str, dict[str, float]] = {
    "robot-mbd": {"t_chroma": 0.25, "t_area": 2.0}}


def grouper_for(config: object = "default", t_chroma: float | None = None,
                t_area: float | None = None, **params) -> FragmentGrouper:
    """The grouper that goes with a perception configuration (its name, as in
    :data:`curiosa.config.CONFIGS`; a :class:`~curiosa.config.PerceptionConfig` or an
    unknown name gets the thesis's thresholds): :class:`FragmentGrouper` with the
    thresholds of :data:`GROUPER_FOR_CONFIG`, where ``t_chroma`` and ``t_area`` (unless
    None, as the command-line options pass them when not given) and the other ``params``
    take precedence."""
    chosen = dict(GROUPER_FOR_CONFIG.get(config, {})) if isinstance(config, str) else {}
    chosen.update(params)
    for key, value in (("t_chroma", t_chroma), ("t_area", t_area)):
        if value is not None:
            chosen[key] = value
    return FragmentGrouper(**chosen)


#: Largest chromaticity distance at which a keypoint link joins two groups
#: (:func:`link_groups`). Keypoint cross-detections alone chain different objects
#: together (simulator bench, 20 objects: 56 right links and 7 wrong); with the colours
#: this close as well, one component in two seeds held two objects.
LINK_MAX_CHROMA = 0.2
#: Fragments per group :func:`link_groups` looks at (evenly spaced over the members).
LINK_FRAGMENTS = 15


def link_groups(
    groups: Sequence[Group],
    detect: Callable[[np.ndarray, int], Iterable[int]],
    max_chroma: float = LINK_MAX_CHROMA,
    per_group: int = LINK_FRAGMENTS,
) -> list[list[int]]:
    """Join the groups that show one object, without labels.

    Group ``A`` links to group ``B`` when ``B``'s detector fires on one of ``A``'s
    fragments, searched as if ``A`` had never been learned, and the two groups'
    chromaticity histograms are closer than ``max_chroma``; linked groups are joined
    transitively.

    Parameters
    ----------
    groups : sequence of Group
        Groups with their members' crops (those without crops are never looked at but
        can still be linked to).
    detect : callable
        ``detect(crop, group_id)`` -> the ids of the groups whose detectors fire on the
        RGB uint8 crop, a fragment of group ``group_id``, searching as if that group had
        never been learned (its own detector would claim the fragment): e.g. the labels
        of :meth:`curiosa.detectors.KeypointDetector.detect` with
        ``exclude=[group_id]``. Ids of groups not in ``groups`` are ignored.
    max_chroma : float in (0, 1], default LINK_MAX_CHROMA
    per_group : int >= 1, default LINK_FRAGMENTS
        Fragments looked at per group, evenly spaced over its members.

    Returns
    -------
    list of list of int
        Every group id exactly once, in components of linked groups; the components with
        the most fragments first, the ids within one largest group first.
    """
    _check_link_params(max_chroma, per_group)
    by_id = {g.id: g for g in groups}
    parent = {gid: gid for gid in by_id}

    def root(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for g in groups:
        for b in group_links(g, by_id, detect, max_chroma, per_group):
            parent[root(b)] = root(g.id)
    comps: dict[int, list[int]] = {}
    for gid in by_id:
        comps.setdefault(root(gid), []).append(gid)
    out = [sorted(c, key=lambda i: (-len(by_id[i]), i)) for c in comps.values()]
    return sorted(out, key=lambda c: (-sum(len(by_id[i]) for i in c), c[0]))


def group_links(
    group: Group,
    others: dict[int, Group],
    detect: Callable[[np.ndarray, int], Iterable[int]],
    max_chroma: float = LINK_MAX_CHROMA,
    per_group: int = LINK_FRAGMENTS,
    crops: Sequence[np.ndarray] | None = None,
) -> list[int]:
    """The groups of ``others`` (by id) that ``group`` links to, by the rule of
    :func:`link_groups`: ``detect`` fires on one of ``group``'s fragments (up to
    ``per_group``, evenly spaced) and the colours are within ``max_chroma``.
    ``crops``: the fragments' crops when the members hold none (e.g. read from
    :mod:`curiosa.memory`). Returns sorted ids."""
    _check_link_params(max_chroma, per_group)
    if crops is None:
        crops = [m.crop for m in group.members if m.crop is not None]
    if not len(crops):
        return []
    pick = np.unique(np.linspace(0, len(crops) - 1, min(per_group, len(crops))).astype(int))
    fired = {int(b) for i in pick for b in detect(crops[i], group.id)} - {group.id}
    return [b for b in sorted(fired & others.keys())
            if chroma_distance(group.chroma, others[b].chroma)[0] < max_chroma]


def _check_link_params(max_chroma: float, per_group: int) -> None:
    if not 0.0 < max_chroma <= 1.0:
        raise ParameterError(f"max_chroma must be in (0, 1], got {max_chroma!r}")
    if isinstance(per_group, bool) or not isinstance(per_group, int) or per_group < 1:
        raise ParameterError(f"per_group must be an integer >= 1, got {per_group!r}")


def merge_groups(groups: Sequence[Group], group_id: int | None = None) -> Group:
    """One group holding the members of ``groups`` (e.g. a component of
    :func:`link_groups`), with its summary over all of them.

    ``group_id`` defaults to the id of the largest of ``groups``. The groups themselves
    are left as they are.
    """
    if not groups:
        raise ParameterError("merge_groups needs at least one group")
    if group_id is None:
        group_id = max(groups, key=len).id
    out = Group(id=group_id)
    for g in groups:
        for m in g.members:
            out.add(m)
    return out
