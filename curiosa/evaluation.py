"""Saliency evaluation: every method over a dataset, in parallel, with the thesis's and the
community's metrics (spec §6, issue 3).

Methods (rows of the results table)
-----------------------------------
``curiosa``
    :func:`curiosa.extract` with the default configuration and fixed p = 0.4.
``curiosa-thesis``
    The thesis configuration, p = 0.4.
``curiosa-learned``
    Default configuration with p = None: the learned attention-scale estimator
    (:mod:`curiosa.attention`, §3.6). Skipped, with a note, while it is not installed.
``<peer>+adaptive``, ``<peer>+meanshift``
    A map-only peer (``ft`` frequency-tuned, ``sr`` spectral residual, ``fg``
    fine-grained, ``hc``/``rc`` Cheng's histogram/region contrast, ``mb`` minimum barrier;
    from :mod:`curiosa.peers`) binarised two ways, as the thesis compared them: the
    field's adaptive threshold (2 × the map's mean) and mean-shift segmentation keeping
    segments whose mean saliency is above 2 × the map's mean.

For a curiosa row the *binary* result is the union of the fragments' masks (what the
robot would learn from) and its *map* is the final saliency map (Eq. 6). Scores:

* thesis P, R, F (Eq. 12, α = 0.5) on the binary result, per image then averaged;
* community Fβ (β² = 0.3) of the binary result (``fbeta_binary``);
* community metrics of the map through pysodmetrics (Fβ adaptive and max, MAE,
  S-measure, E-measure adaptive and mean), see :mod:`curiosa.metrics`. The two rows of a
  peer share one map, so they share these figures;
* milliseconds per image, measured inside the worker around the method alone, as CPU
  time of the worker process (``time.process_time``; one thread per worker and OpenCV
  held to one thread, so this is single-core time and robust to other jobs sharing the
  machine; wall-clock time is kept as ``wall_ms``). Image decoding and scoring are
  excluded; a peer row counts its map and its binarisation, mean shift included (computed
  once per image, its time charged to every ``+meanshift`` row). Each worker runs every
  method once untimed before its first timed image (JIT compilation, caches).

Parallelism
-----------
Images are cut into batches (10 by default) and each batch is one task on a
dask.distributed cluster: by default a ``LocalCluster`` of ``workers`` worker processes
with one thread each; with ``scheduler`` an existing cluster at that address. Tasks carry
file paths, never arrays: each worker reads its own images and returns only scores and
summed curves. ``workers=0`` runs everything in this process, without dask (debugging).
"""

from __future__ import annotations

import contextlib
import html
import json
import os
import platform
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .datasets import SaliencyDataset, load_dataset, load_pair
from .errors import CuriosaError, DatasetError, ParameterError
from .metrics import PRF, MapMetrics, f_beta, map_scores, mean_prf, thesis_prf
from .parallel import dask_client

#: Peer short names -> function names in :mod:`curiosa.peers`, and a label.
PEER_FUNCTIONS: dict[str, tuple[str, str]] = {
    "ft": ("frequency_tuned", "frequency-tuned (Achanta 2009)"),
    "sr": ("spectral_residual", "spectral residual (Hou & Zhang 2007, OpenCV)"),
    "fg": ("fine_grained", "fine-grained (Montabone & Soto 2010, OpenCV)"),
    "hc": ("histogram_contrast", "histogram contrast HC (Cheng 2011)"),
    "rc": ("region_contrast", "region contrast RC (Cheng 2011)"),
    "mb": ("minimum_barrier", "minimum barrier MB+ (Zhang 2015)"),
}
#: How a map-only peer is made binary: row suffix -> function name in curiosa.peers.
BINARIZERS: dict[str, tuple[str, str]] = {
    "adaptive": ("adaptive_threshold", "threshold 2 × mean"),
    "meanshift": ("segment_threshold", "mean-shift segments, mean saliency > 2 × mean"),
}
#: curiosa rows -> (config, p, label); p None = learned estimator.
CURIOSA_METHODS: dict[str, tuple[str, float | None, str]] = {
    "curiosa": ("default", 0.4, "curiosa, default config, p = 0.4"),
    "curiosa-thesis": ("thesis", 0.4, "curiosa, thesis config, p = 0.4"),
    "curiosa-learned": ("default", None, "curiosa, default config, learned p (§3.6)"),
}
#: The row whose best and worst images make the gallery, in order of preference.
GALLERY_METHODS = ("curiosa", "curiosa-learned", "curiosa-thesis")


# --------------------------------------------------------------------------- methods


def _peers_module():
    try:
        from . import peers
    except ImportError:
        return None
    return peers


def learned_available() -> bool:
    """True when :mod:`curiosa.attention` is importable and its weights are installed."""
    try:
        from . import attention
    except ImportError:
        return False
    check = getattr(attention, "estimator_available", None)
    return bool(check()) if callable(check) else hasattr(attention, "estimate_p")


def available_methods() -> tuple[list[str], list[str]]:
    """All row names that can run here, and notes on those that cannot.

    Returns
    -------
    rows : list of str
        In table order: curiosa rows, then each peer's two rows.
    notes : list of str
        One line per method left out, saying why.
    """
    rows: list[str] = []
    notes: list[str] = []
    for name in CURIOSA_METHODS:
        if name == "curiosa-learned" and not learned_available():
            notes.append(
                "curiosa-learned skipped: the learned attention-scale estimator "
                "(curiosa.attention) is not installed yet"
            )
            continue
        rows.append(name)
    peers = _peers_module()
    if peers is None:
        notes.append("peers skipped: curiosa.peers is not importable")
        return rows, notes
    for short, (fn_name, _label) in PEER_FUNCTIONS.items():
        if not callable(getattr(peers, fn_name, None)):
            notes.append(f"{short} skipped: curiosa.peers.{fn_name} does not exist")
            continue
        for suffix, (bin_name, _) in BINARIZERS.items():
            if callable(getattr(peers, bin_name, None)):
                rows.append(f"{short}+{suffix}")
            else:
                notes.append(f"{short}+{suffix} skipped: curiosa.peers.{bin_name} missing")
    return rows, notes


def resolve_methods(spec: str | Sequence[str] | None) -> tuple[list[str], list[str]]:
    """Turn a ``--methods`` value into row names.

    Accepts row names (``curiosa``, ``ft+adaptive``), a peer's short name (``ft``: both its
    rows), ``peers`` (every peer row), ``curiosa-all`` (every curiosa row) and ``all``
    (the default when ``spec`` is None or empty). Comma-separated strings are split.

    Returns
    -------
    rows, notes
        The rows to run (table order, no duplicates) and notes on methods skipped.

    Raises
    ------
    curiosa.ParameterError
        An unknown name, or a known method that cannot run here (names the reason).
    """
    avail, notes = available_methods()
    if spec is None or (isinstance(spec, str) and not spec.strip()):
        return avail, notes
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    wanted: list[str] = []
    for raw in items:
        name = raw.strip().lower()
        if not name:
            continue
        if name == "all":
            wanted.extend(avail)
        elif name == "peers":
            wanted.extend(r for r in avail if "+" in r)
        elif name == "curiosa-all":
            wanted.extend(r for r in avail if r.startswith("curiosa"))
        elif name in PEER_FUNCTIONS:
            rows = [f"{name}+{s}" for s in BINARIZERS]
            ok = [r for r in rows if r in avail]
            if not ok:
                raise ParameterError(_unavailable(name, notes))
            wanted.extend(ok)
        elif name in avail:
            wanted.append(name)
        elif name in CURIOSA_METHODS or _is_peer_row(name):
            raise ParameterError(_unavailable(name, notes))
        else:
            known = ", ".join(
                list(CURIOSA_METHODS)
                + list(PEER_FUNCTIONS)
                + [f"PEER+{s}" for s in BINARIZERS]
                + ["peers", "curiosa-all", "all"]
            )
            raise ParameterError(f"unknown method {raw.strip()!r}; known: {known}")
    seen: set[str] = set()
    order = {r: i for i, r in enumerate(avail)}
    rows = sorted((r for r in wanted if not (r in seen or seen.add(r))), key=order.__getitem__)
    return rows, []


def _is_peer_row(name: str) -> bool:
    peer, _, suffix = name.partition("+")
    return peer in PEER_FUNCTIONS and suffix in BINARIZERS


def _unavailable(name: str, notes: list[str]) -> str:
    why = [n for n in notes if n.startswith(name.split("+")[0]) or n.startswith("peers")]
    return f"method {name!r} cannot run here: " + ("; ".join(why) or "not available")


def describe(row: str) -> str:
    """A one-line label of a row for tables and plots."""
    if row in CURIOSA_METHODS:
        return CURIOSA_METHODS[row][2]
    peer, _, suffix = row.partition("+")
    return f"{PEER_FUNCTIONS[peer][1]}, {BINARIZERS[suffix][1]}"


def _families(rows: Iterable[str]) -> dict[str, list[str]]:
    """Group rows by the computation they share: a curiosa row alone, a peer's rows."""
    fam: dict[str, list[str]] = {}
    for r in rows:
        fam.setdefault(r.partition("+")[0], []).append(r)
    return fam


# --------------------------------------------------------------------------- worker side

_WARM: set[str] = set()


def _now() -> np.ndarray:
    """(CPU seconds of this process, wall seconds): method times are taken on both."""
    return np.array([time.process_time(), time.perf_counter()])


class _Shared:
    """Per-image work shared by several rows: the mean-shift segmentation that every
    ``+meanshift`` row uses is computed once (timed once, and charged to each row)."""

    def __init__(self, image: np.ndarray):
        self.image = image
        self._labels: np.ndarray | None = None
        self.seg_ms = np.zeros(2)

    def meanshift_labels(self) -> np.ndarray:
        if self._labels is None:
            peers = _peers_module()
            t0 = _now()
            self._labels = peers.mean_shift(self.image)
            self.seg_ms = (_now() - t0) * 1000.0
        return self._labels


def _run_family(
    family: str, rows: list[str], image: np.ndarray, p: float, shared: _Shared | None = None
):
    """Run one method family on an image.

    Returns ``(map, {row: (binary, ms)})`` with ``ms`` = (CPU ms, wall ms).
    """
    if family in CURIOSA_METHODS:
        from .extraction import extract

        config, fixed_p, _ = CURIOSA_METHODS[family]
        use_p = p if fixed_p is not None else None
        t0 = _now()
        ex = extract(image, use_p, config=config)
        ms = (_now() - t0) * 1000.0
        binary = np.zeros(image.shape[:2], bool)
        for f in ex.fragments:
            binary |= f.mask
        return ex.saliency, {family: (binary, ms)}
    peers = _peers_module()
    shared = shared or _Shared(image)
    fn = getattr(peers, PEER_FUNCTIONS[family][0])
    t0 = _now()
    sal = fn(image)
    t_map = (_now() - t0) * 1000.0
    out = {}
    for row in rows:
        binarize = getattr(peers, BINARIZERS[row.partition("+")[2]][0])
        if row.endswith("+meanshift"):
            labels = shared.meanshift_labels()
            t0 = _now()
            binary = binarize(image, sal, segmentation=labels)
            ms = t_map + shared.seg_ms + (_now() - t0) * 1000.0
        else:
            t0 = _now()
            binary = binarize(sal)
            ms = t_map + (_now() - t0) * 1000.0
        out[row] = (np.asarray(binary, bool), ms)
    return sal, out


def evaluate_batch(
    items: Sequence[tuple[str, str, str]], rows: Sequence[str], p: float = 0.4
) -> dict[str, Any]:
    """Score ``rows`` on a batch of images; the task a dask worker runs.

    Parameters
    ----------
    items : sequence of (stem, image path, mask path)
    rows : sequence of str
        Row names (see :func:`resolve_methods`).
    p : float
        The fixed attention scale of the fixed-p curiosa rows.

    Returns
    -------
    dict
        ``images``: per image ``{"stem", "gt_fraction", "scores": {row: {...}}}``;
        ``maps``: ``{row: MapMetrics}`` (summed curves of the batch);
        ``errors``: messages of images or methods that failed.
    """
    try:
        import cv2

        cv2.setNumThreads(1)  # one core per worker: no hidden thread pools
    except Exception:  # pragma: no cover
        pass
    fams = _families(rows)
    maps: dict[str, MapMetrics] = {r: MapMetrics() for r in rows}
    images: list[dict] = []
    errors: list[str] = []
    for stem, ip, mp in items:
        try:
            image, gt = load_pair(ip, mp)
        except CuriosaError as exc:
            errors.append(str(exc))
            continue
        rec: dict[str, Any] = {
            "stem": stem,
            "size": [int(image.shape[1]), int(image.shape[0])],
            "gt_fraction": round(float(gt.mean()), 5),
            "scores": {},
        }
        shared = _Shared(image)
        for fam, fam_rows in fams.items():
            try:
                if fam not in _WARM:
                    _run_family(fam, fam_rows, image, p)
                    _WARM.add(fam)
                sal, results = _run_family(fam, fam_rows, image, p, shared)
                ms_ = map_scores(sal, gt)
            except Exception as exc:  # a method crashing on one image must not stop all
                errors.append(f"{fam} failed on {Path(ip).name}: {type(exc).__name__}: {exc}")
                continue
            for row, (binary, ms) in results.items():
                prf = thesis_prf(binary, gt)
                maps[row].add(ms_)
                rec["scores"][row] = {
                    "precision": round(prf.precision, 5),
                    "recall": round(prf.recall, 5),
                    "f": round(prf.f, 5),
                    "fbeta_binary": round(f_beta(binary, gt), 5),
                    "fbeta_adaptive": round(ms_.fbeta_adaptive, 5),
                    "mae": round(ms_.mae, 5),
                    "s_measure": round(ms_.s_measure, 5),
                    "pred_fraction": round(float(binary.mean()), 5),
                    "ms": round(float(ms[0]), 3),
                    "wall_ms": round(float(ms[1]), 3),
                }
        images.append(rec)
    return {"images": images, "maps": maps, "errors": errors}


# --------------------------------------------------------------------------- driver


@dataclass
class EvaluationResult:
    """What :func:`evaluate` measured and wrote.

    Attributes
    ----------
    summary : dict
        The content of ``results.json``.
    out_dir : Path or None
        Where the files went.
    files : dict of str -> Path
        ``json``, ``markdown``, ``pr_curves``, ``gallery`` (when written).
    """

    summary: dict
    out_dir: Path | None = None
    files: dict[str, Path] = field(default_factory=dict)

    def row(self, name: str) -> dict:
        """The aggregate figures of one method row."""
        return self.summary["methods"][name]


def _batches(ds: SaliencyDataset, size: int) -> list[list[tuple[str, str, str]]]:
    items = [
        (ip.stem, str(ip), str(mp)) for ip, mp in zip(ds.image_paths, ds.mask_paths, strict=True)
    ]
    return [items[k : k + size] for k in range(0, len(items), size)]


def _run_tasks(
    batches: list[list[tuple[str, str, str]]],
    rows: list[str],
    p: float,
    workers: int | None,
    scheduler: str | None,
    client: Any,
    progress: bool,
    desc: str,
) -> tuple[list[dict], dict]:
    from tqdm import tqdm

    n_images = sum(len(b) for b in batches)
    bar = tqdm(total=n_images, desc=desc, unit="img", disable=not progress, smoothing=0.1)
    results: list[dict] = []
    info: dict[str, Any] = {}
    try:
        if client is None and workers == 0 and scheduler is None:
            info.update(mode="in-process", workers=0)
            for b in batches:
                results.append(evaluate_batch(b, rows, p))
                bar.update(len(b))
            return results, info
        from distributed import as_completed

        with contextlib.ExitStack() as stack:
            if client is None:
                client = stack.enter_context(dask_client(workers, scheduler))
                if scheduler is not None:
                    info.update(mode="scheduler", scheduler=scheduler)
                else:
                    info.update(mode="LocalCluster", workers=workers or os.cpu_count() or 1)
            else:
                info.update(mode="client", scheduler=str(client.scheduler.address))
            info["n_workers"] = len(client.scheduler_info().get("workers", {}))
            futures = [
                client.submit(
                    evaluate_batch, b, rows, p, pure=False, key=f"curiosa-eval-{k}-{time.time_ns()}"
                )
                for k, b in enumerate(batches)
            ]
            sizes = {f.key: len(b) for f, b in zip(futures, batches, strict=True)}
            for fut in as_completed(futures):
                results.append(fut.result())
                bar.update(sizes[fut.key])
                fut.release()
    finally:
        bar.close()
    return results, info


def evaluate(
    dataset: str | os.PathLike | SaliencyDataset,
    methods: str | Sequence[str] | None = None,
    *,
    split: str = "test",
    limit: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    out: str | os.PathLike | None = None,
    batch_size: int = 10,
    p: float = 0.4,
    gallery: int = 6,
    progress: bool = True,
    update: bool = False,
) -> EvaluationResult:
    """Run methods over a dataset and score them; optionally write the report files.

    Parameters
    ----------
    dataset : path or SaliencyDataset
        A dataset folder (see :mod:`curiosa.datasets`) or an opened dataset.
    methods : str or list of str, optional
        See :func:`resolve_methods`; all available methods by default.
    split : {"test", "train", "all"}
        The part of the dataset (see :mod:`curiosa.datasets`). Ignored when ``dataset``
        is already a split.
    limit : int, optional
        Evaluate only the first ``limit`` images of the split (in sorted order).
    workers : int, optional
        Worker processes of the local cluster (default: number of cores); 0 = in this
        process without dask.
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://host:8786``) to use instead.
    client : distributed.Client, optional
        An existing client (several evaluations on one cluster).
    out : path, optional
        Folder for ``results.json``, ``results.md``, ``pr_curves.png`` and
        ``gallery/``; nothing is written when None.
    batch_size : int
        Images per task.
    p : float
        Attention scale of the fixed-p curiosa rows.
    gallery : int
        Number of best and of worst images (by thesis F of the gallery row) shown.
    progress : bool
        Show a progress bar.
    update : bool
        Merge into the ``results.json`` already in ``out`` (see :func:`merge_summaries`):
        the methods run now replace or join the rows there, the others are kept. Use it to
        re-run only curiosa's rows after a change, leaving the peers' rows as they were.

    Returns
    -------
    EvaluationResult

    Raises
    ------
    curiosa.DatasetError, curiosa.ParameterError
    """
    if workers is not None and workers < 0:
        raise ParameterError(f"workers must be >= 0, got {workers}")
    if workers and scheduler:
        raise ParameterError("give either workers or a scheduler address, not both")
    if batch_size < 1:
        raise ParameterError(f"batch_size must be >= 1, got {batch_size}")
    if not 0.0 < p <= 1.0:
        raise ParameterError(f"p must be in (0, 1], got {p}")
    ds = dataset if isinstance(dataset, SaliencyDataset) else load_dataset(dataset)
    if ds.split_name == "all":
        ds = ds.split(split)
    ds = ds.head(limit)
    if len(ds) == 0:
        raise DatasetError(f"{ds.name}: the {ds.split_name!r} split is empty")
    rows, notes = resolve_methods(methods)
    if not rows:
        raise ParameterError("no method to evaluate: " + "; ".join(notes))
    load0 = _loadavg()
    t0 = time.perf_counter()
    results, info = _run_tasks(
        _batches(ds, batch_size),
        rows,
        p,
        workers,
        scheduler,
        client,
        progress,
        f"{ds.name}/{ds.split_name}",
    )
    wall = time.perf_counter() - t0
    info["load_average"] = {"start": load0, "end": _loadavg()}
    summary = _summarise(ds, rows, notes, results, info, wall, p, batch_size, limit)
    if update:
        if out is None:
            raise ParameterError("update needs an output folder holding results.json")
        old_path = Path(out) / "results.json"
        if old_path.is_file():
            summary = merge_summaries(json.loads(old_path.read_text()), summary)
    res = EvaluationResult(summary)
    if out is not None:
        res.out_dir = Path(out)
        res.files = write_report(res, ds, gallery=gallery, p=p)
    return res


def merge_summaries(old: dict, new: dict) -> dict:
    """Rows of ``new`` replace or join those of ``old`` (same dataset, split and images).

    Rows only in ``old`` are kept as they were; ``runs`` lists every run's information
    and ``row_runs`` which run each row comes from.

    Raises
    ------
    curiosa.ParameterError
        The two evaluations are not of the same images.
    """
    key = ("dataset", "split", "limit")
    if any(old.get(k) != new.get(k) for k in key):
        raise ParameterError(
            "cannot merge evaluations of different images: "
            + ", ".join(f"{k} {old.get(k)!r} vs {new.get(k)!r}" for k in key)
        )
    old_stems = [im["stem"] for im in old["images"]]
    new_stems = [im["stem"] for im in new["images"]]
    if old_stems != new_stems:
        missing = sorted(set(old_stems) ^ set(new_stems))
        raise ParameterError(
            f"cannot merge: the evaluations scored different images ({len(missing)} differ, "
            f"e.g. {', '.join(missing[:5])})"
        )
    runs = list(old.get("runs", [old["run"]])) + [new["run"]]
    row_runs = dict(old.get("row_runs", {r: 0 for r in old["rows"]}))
    for r in new["rows"]:
        row_runs[r] = len(runs) - 1
    order = list(CURIOSA_METHODS) + [f"{pe}+{b}" for pe in PEER_FUNCTIONS for b in BINARIZERS]
    rows = sorted(
        set(old["rows"]) | set(new["rows"]),
        key=lambda r: order.index(r) if r in order else len(order),
    )
    methods = {r: (new["methods"][r] if r in new["methods"] else old["methods"][r]) for r in rows}
    images = []
    for a, b in zip(old["images"], new["images"], strict=True):
        scores = dict(a["scores"])
        scores.update(b["scores"])
        images.append(dict(a, scores={r: scores[r] for r in rows if r in scores}))
    notes = [n for n in new["notes"] if not any(n.startswith(r) for r in rows)]
    return dict(
        new,
        rows=rows,
        methods=methods,
        images=images,
        runs=runs,
        row_runs=row_runs,
        notes=notes,
        errors=list(dict.fromkeys(old.get("errors", []) + new["errors"])),
    )


def _loadavg() -> list[float] | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):  # pragma: no cover - not on every OS
        return None


def _summarise(ds, rows, notes, results, info, wall, p, batch_size, limit) -> dict:
    order = {s: i for i, s in enumerate(ds.stems)}
    images = sorted((im for r in results for im in r["images"]), key=lambda d: order[d["stem"]])
    errors = [e for r in results for e in r["errors"]]
    methods: dict[str, dict] = {}
    for row in rows:
        mm = MapMetrics()
        for r in results:
            mm.merge(r["maps"][row])
        scored = [im["scores"][row] for im in images if row in im["scores"]]
        prf = mean_prf([PRF(s["precision"], s["recall"], s["f"]) for s in scored])
        ms = np.array([s["ms"] for s in scored], np.float64)
        wall_ms = np.array([s["wall_ms"] for s in scored], np.float64)
        frac = np.array([s["pred_fraction"] for s in scored], np.float64)
        fb = np.array([s["fbeta_binary"] for s in scored], np.float64)
        methods[row] = {
            "description": describe(row),
            "n": len(scored),
            "thesis": {"precision": prf.precision, "recall": prf.recall, "f": prf.f},
            "fbeta_binary": float(fb.mean()) if fb.size else float("nan"),
            "map": mm.summary(),
            "ms_per_image": float(ms.mean()) if ms.size else float("nan"),
            "ms_median": float(np.median(ms)) if ms.size else float("nan"),
            "wall_ms_per_image": float(wall_ms.mean()) if ms.size else float("nan"),
            "empty_fraction": float((frac == 0).mean()) if frac.size else float("nan"),
            "mean_pred_fraction": float(frac.mean()) if frac.size else float("nan"),
        }
    gt = np.array([im["gt_fraction"] for im in images], np.float64)
    return {
        "dataset": ds.name,
        "root": str(ds.root),
        "split": ds.split_name,
        "limit": limit,
        "n_images": len(images),
        "n_requested": len(ds),
        "mean_gt_fraction": float(gt.mean()) if gt.size else float("nan"),
        "p": p,
        "batch_size": batch_size,
        "run": dict(
            info,
            wall_seconds=round(wall, 2),
            host=platform.node(),
            cpu_count=os.cpu_count(),
            date=time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        ),
        "notes": notes,
        "errors": errors,
        "rows": rows,
        "methods": methods,
        "images": images,
    }


# --------------------------------------------------------------------------- report

_COLUMNS = (
    ("thesis F", lambda m: m["thesis"]["f"]),
    ("P", lambda m: m["thesis"]["precision"]),
    ("R", lambda m: m["thesis"]["recall"]),
    ("Fβ bin", lambda m: m["fbeta_binary"]),
    ("Fβ adp", lambda m: m["map"]["fbeta_adaptive"]),
    ("Fβ max", lambda m: m["map"]["fbeta_max"]),
    ("MAE", lambda m: m["map"]["mae"]),
    ("S", lambda m: m["map"]["s_measure"]),
    ("E adp", lambda m: m["map"]["e_adaptive"]),
    ("E mean", lambda m: m["map"]["e_mean"]),
    ("empty", lambda m: m["empty_fraction"]),
)


def markdown_table(summary: dict, rows: Sequence[str] | None = None) -> str:
    """The results table of one evaluation as GitHub markdown."""
    rows = list(rows or summary["rows"])
    head = "| method | " + " | ".join(c for c, _ in _COLUMNS) + " | ms/img |"
    sep = "|---|" + "---:|" * (len(_COLUMNS) + 1)
    lines = [head, sep]
    for r in rows:
        m = summary["methods"][r]
        vals = " | ".join(f"{fn(m):.3f}" for _, fn in _COLUMNS)
        lines.append(f"| {r} | {vals} | {m['ms_per_image']:.1f} |")
    return "\n".join(lines)


COLUMN_LEGEND = (
    "thesis F/P/R: Eq. 12 (α = 0.5) on the binary result, per image then averaged. "
    "Fβ bin: Fβ (β² = 0.3) of the binary result. Fβ adp / Fβ max, MAE, S, E adp / E mean: "
    "pysodmetrics 1.6.2 on the saliency map (min–max normalised; for curiosa the Eq. 6 map; "
    "a peer's two rows share one map). empty: fraction of images with an empty binary "
    "result. ms/img: CPU time of the method per image inside one worker (one core, "
    "single-threaded), mean over images."
)


#: Failure modes of a binary result, tested in this order (see :func:`failure_modes`).
FAILURE_MODES = (
    ("good", "F >= 0.8"),
    ("empty", "nothing extracted"),
    ("missed", "P < 0.2: the extraction is (almost) all background"),
    ("too large", "R >= 0.8, P < 0.8: the object and a lot of background"),
    ("too small", "P >= 0.8, R < 0.8: only part of the object"),
    ("partial", "the rest: part of the object and some background"),
)


def _failure_mode(sc: dict) -> str:
    if sc["f"] >= 0.8:
        return "good"
    if sc["pred_fraction"] == 0:
        return "empty"
    if sc["precision"] < 0.2:
        return "missed"
    if sc["recall"] >= 0.8:
        return "too large"
    if sc["precision"] >= 0.8:
        return "too small"
    return "partial"


def failure_modes(summary: dict, row: str) -> dict:
    """Share of images in each :data:`FAILURE_MODES` class for one row, the mean F within
    each class, and the worst stems of each failing class.

    Returns
    -------
    dict
        ``{mode: {"fraction", "mean_f", "examples": [stem, ...]}}``.
    """
    per: dict[str, list[tuple[float, str]]] = {m: [] for m, _ in FAILURE_MODES}
    for im in summary["images"]:
        sc = im["scores"].get(row)
        if sc is not None:
            per[_failure_mode(sc)].append((sc["f"], im["stem"]))
    n = max(1, sum(len(v) for v in per.values()))
    out = {}
    for mode, items in per.items():
        items.sort()
        out[mode] = {
            "fraction": len(items) / n,
            "mean_f": float(np.mean([f for f, _ in items])) if items else float("nan"),
            "examples": [st for _, st in items[:5]] if mode != "good" else [],
        }
    return out


def failure_table(summary: dict, rows: Sequence[str]) -> str:
    """Markdown: per row, the share of images in each failure mode."""
    head = "| method | " + " | ".join(m for m, _ in FAILURE_MODES) + " |"
    lines = [head, "|---|" + "---:|" * len(FAILURE_MODES)]
    for r in rows:
        fm = failure_modes(summary, r)
        lines.append(
            f"| {r} | " + " | ".join(f"{fm[m]['fraction']:.2f}" for m, _ in FAILURE_MODES) + " |"
        )
    return "\n".join(lines)


FAILURE_LEGEND = (
    "Failure modes (per image, first that applies): "
    + "; ".join(f"{m}: {d}" for m, d in FAILURE_MODES)
    + "."
)


def results_json(summary: dict) -> str:
    """``results.json`` text: aggregates indented, then one line per image."""
    head = {k: v for k, v in summary.items() if k != "images"}
    body = json.dumps(head, indent=1, allow_nan=True)
    lines = ",\n".join(
        "  " + json.dumps(im, allow_nan=True, separators=(",", ":")) for im in summary["images"]
    )
    return body[:-2] + ',\n "images": [\n' + lines + "\n ]\n}\n"


def describe_runs(s: dict) -> str:
    """One sentence on the run(s) a summary comes from (several after ``update``)."""

    def one(run: dict) -> str:
        load = (run.get("load_average") or {}).get("start")
        return (
            f"{run['date']}, {run.get('mode')} with "
            f"{run.get('n_workers', run.get('workers'))} worker(s), wall "
            f"{run['wall_seconds']} s" + (f", load average {load[0]}" if load else "")
        )

    runs = s.get("runs")
    if not runs:
        return f"Run {one(s['run'])}."
    parts = []
    for k, run in enumerate(runs):
        rows = [r for r, i in s["row_runs"].items() if i == k]
        if rows:
            parts.append(f"{one(run)} ({', '.join(rows)})")
    return "Runs: " + "; ".join(parts) + "."


def write_report(
    res: EvaluationResult, ds: SaliencyDataset, gallery: int = 6, p: float = 0.4
) -> dict[str, Path]:
    """Write ``results.json``, ``results.md``, ``pr_curves.png`` and ``gallery/`` into
    ``res.out_dir``; return the paths."""
    out = res.out_dir
    assert out is not None
    out.mkdir(parents=True, exist_ok=True)
    s = res.summary
    files: dict[str, Path] = {}
    files["json"] = out / "results.json"
    files["json"].write_text(results_json(s))
    files["pr_curves"] = write_pr_curves(s, out / "pr_curves.png")
    gal = write_gallery(s, ds, out / "gallery", k=gallery, p=p)
    if gal is not None:
        files["gallery"] = gal
    md = [
        f"# Saliency evaluation: {s['dataset']} ({s['split']} split, {s['n_images']} images)",
        "",
        describe_runs(s)
        + f" Batch {s['batch_size']}, fixed p = {s['p']}"
        + (f"; limited to the first {s['limit']} images" if s["limit"] else "")
        + ".",
        "",
        markdown_table(s),
        "",
        COLUMN_LEGEND,
        "",
    ]
    md += [f"- {r}: {s['methods'][r]['description']}" for r in s["rows"]]
    md += ["", "## Failure modes", "", failure_table(s, s["rows"]), "", FAILURE_LEGEND]
    gal_row = next((r for r in GALLERY_METHODS if r in s["rows"]), None)
    if gal_row is not None:
        fm = failure_modes(s, gal_row)
        md += ["", f"Worst images of {gal_row} per mode:"]
        md += [f"- {m}: {', '.join(v['examples'])}" for m, v in fm.items() if v["examples"]]
    if s["notes"]:
        md += ["", "Notes:"] + [f"- {n}" for n in s["notes"]]
    if s["errors"]:
        md += ["", f"Errors ({len(s['errors'])}):"] + [f"- {e}" for e in s["errors"][:30]]
    md += ["", "Precision–recall curves: `pr_curves.png`."]
    if gal is not None:
        md.append("Best and worst images: `gallery/index.html`.")
    files["markdown"] = out / "results.md"
    files["markdown"].write_text("\n".join(md) + "\n")
    return files


def write_pr_curves(summary: dict, path: Path) -> Path:
    """Mean precision–recall curve of every map (256 thresholds) and the mean (R, P) point
    of every binary result."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10.0, 6.0), dpi=110)
    cmap = plt.get_cmap("tab10")
    fams = _families(summary["rows"])
    markers = {"adaptive": "o", "meanshift": "s"}
    for k, (fam, rows) in enumerate(fams.items()):
        color = cmap(k % 10)
        curve = summary["methods"][rows[0]]["map"]["pr_curve"]
        if curve["recall"]:
            ax.plot(curve["recall"], curve["precision"], color=color, lw=1.4, label=f"{fam} map")
        for r in rows:
            m = summary["methods"][r]
            mk = markers.get(r.partition("+")[2], "*")
            ax.plot(
                [m["thesis"]["recall"]],
                [m["thesis"]["precision"]],
                mk,
                color=color,
                ms=9 if mk == "*" else 7,
                mec="black",
                mew=0.6,
                label=f"{r} (binary)",
            )
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.grid(alpha=0.3)
    ax.set_title(f"{summary['dataset']} {summary['split']} ({summary['n_images']} images)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), ncol=1)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


_GALLERY_KINDS = ("image", "gt", "saliency", "extraction")
#: Long side of the gallery's pictures (JPEG), to keep bench/results small.
GALLERY_SIDE = 320


def _save_thumb(path: Path, rgb: np.ndarray) -> None:
    import cv2

    h, w = rgb.shape[:2]
    scale = GALLERY_SIDE / max(h, w)
    if scale < 1.0:
        rgb = cv2.resize(rgb, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA)
    if not cv2.imwrite(
        str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85]
    ):
        raise OSError(f"could not write {path}")


def write_gallery(
    summary: dict, ds: SaliencyDataset, folder: Path, k: int = 6, p: float = 0.4
) -> Path | None:
    """HTML page with the ``k`` best and ``k`` worst images of the first curiosa row (by
    thesis F): image, ground truth, saliency map, extraction. Recomputed here (a few
    images), so nothing but scores crossed the cluster."""
    row = next((r for r in GALLERY_METHODS if r in summary["rows"]), None)
    if row is None or k <= 0:
        return None
    from .extraction import extract
    from .visualize import overlay_fragments, saliency_to_rgb

    scored = [
        (im["scores"][row]["f"], im["stem"]) for im in summary["images"] if row in im["scores"]
    ]
    if not scored:
        return None
    scored.sort()
    worst = scored[: min(k, len(scored))]
    best = scored[::-1][: min(k, max(0, len(scored) - len(worst)))]
    index = {s: i for i, s in enumerate(ds.stems)}
    config, fixed_p, _ = CURIOSA_METHODS[row]
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.iterdir():  # pictures of an earlier run
        if old.suffix in (".png", ".jpg") and old.stem.rpartition("_")[2] in _GALLERY_KINDS:
            old.unlink()
    sections = []
    for title, chosen in (("Best", best), ("Worst", worst)):
        trs = []
        for f, stem in chosen:
            image, gt = ds.pair(index[stem])
            ex = extract(image, p if fixed_p is not None else None, config=config)
            sc = next(im for im in summary["images"] if im["stem"] == stem)["scores"][row]
            pictures = {
                "image": image,
                "gt": np.repeat((gt * 255).astype(np.uint8)[:, :, None], 3, axis=2),
                "saliency": saliency_to_rgb(ex.saliency),
                "extraction": overlay_fragments(image, ex.fragments),
            }
            for kind, rgb in pictures.items():
                _save_thumb(folder / f"{stem}_{kind}.jpg", rgb)
            cells = "".join(
                f'<td><img src="{html.escape(stem)}_{kind}.jpg"></td>' for kind in pictures
            )
            trs.append(
                f"<tr><td><b>{html.escape(stem)}</b><br>F = {f:.3f}<br>P = "
                f"{sc['precision']:.3f}<br>R = {sc['recall']:.3f}<br>"
                f"{len(ex.fragments)} object(s)</td>{cells}</tr>"
            )
        sections.append(
            f"<h2>{title} {len(chosen)} by thesis F</h2><table><tr><th></th><th>image</th>"
            f"<th>ground truth</th><th>saliency</th><th>extraction</th></tr>"
            + "".join(trs)
            + "</table>"
        )
    m = summary["methods"][row]
    page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>{html.escape(row)} on {html.escape(ds.name)}</title>
<style>body {{ font-family: sans-serif; margin: 1.5em; }}
table {{ border-collapse: collapse; }} td, th {{ border-bottom: 1px solid #ccc; padding: 5px;
vertical-align: top; }} td img {{ max-width: 240px; max-height: 200px; }}</style></head><body>
<h1>{html.escape(describe(row))}: {html.escape(ds.name)} {html.escape(summary["split"])}</h1>
<p>{m["n"]} images; mean thesis F = {m["thesis"]["f"]:.3f}, P = {m["thesis"]["precision"]:.3f},
R = {m["thesis"]["recall"]:.3f}. Extraction: the objects found (outlined), the rest dimmed.</p>
{"".join(sections)}
</body></html>
"""
    path = folder / "index.html"
    path.write_text(page)
    return path


def default_out_dir(dataset: str | os.PathLike, root: str | os.PathLike = "bench/results") -> Path:
    """``bench/results/evaluate-<dataset folder name>``."""
    return Path(root) / f"evaluate-{Path(dataset).resolve().name}"
