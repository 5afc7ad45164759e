"""Speed benchmark: curiosa's stages and its peers on real images, one thread.

One run times, on real images from ``../shared/data/saliency`` (ECSSD and SOD, evenly
spaced by sorted name) resized to 320x240 and 640x480:

- curiosa, for both shipped configurations (``default`` and ``thesis``), stage by stage
  (siRGB conversion, saliency map from the channels, segmentation from the channels,
  extraction given map and labels) and whole (:func:`curiosa.extract_objects`, p = 0.4);
- the peers a user would pick instead (:mod:`curiosa.peers`): the saliency maps FT, SR,
  FG, HC, RC, MB+; the segmentations Felzenszwalb, SLIC and OpenCV mean-shift
  filtering; and the thesis's peer pipeline, FT map + mean-shift extraction
  (:func:`curiosa.peers.segment_threshold`, whose mean-shift segmentation is filtering
  plus region labelling).

Protocol: the timing runs in a child process whose BLAS/OpenMP/numba pools are limited
to one thread (the variables in :data:`THREAD_ENV` are set before numpy is imported) and
with ``cv2.setNumThreads(1)`` and ``numba.set_num_threads(1)``; every method is called
once untimed on each image (JIT compilation, caches), then ``repeats`` times with
``time.perf_counter_ns`` and the garbage collector off; the per-image median is kept,
and a method's figure at a size is the median over images of those medians (p10 and
p90 over images give the spread). Peak extra memory of one 640x480 extraction is taken
in a fresh child process per pipeline, after a warm-up, by ``tracemalloc`` (numpy's allocations)
and by the resident-set high-water mark (``VmHWM``, reset through
``/proc/self/clear_refs``; it also sees numba's and OpenCV's allocations).

Run ``curiosa bench speed`` (or ``python -m curiosa.bench.speed``); it writes
``speed.json``, ``speed.md`` and ``speed.png`` to ``bench/results``.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
SIZES: tuple[tuple[int, int], ...] = ((320, 240), (640, 480))
CONFIG_NAMES = ("default", "thesis")
P = 0.4
TARGETS = {
    "whole_320x240_ms": 10.0,
    "whole_640x480_ms": 40.0,
    "speedup_vs_ft_meanshift": 20.0,
    "peak_extra_memory_640x480_mb": 50.0,
}
THESIS_2012 = {
    "curiosa_320x240_ms": 100.0,
    "ft_map_320x240_ms": 45.0,
    "ft_meanshift_extraction_320x240_ms": 45.0 + 2900.0,
    "cpu": "Intel i5, 2.25 GHz (thesis §3.4.3)",
}
REPO_ROOT = Path(__file__).resolve().parents[2]


def default_data_dir() -> Path:
    """``$CURIOSA_SALIENCY_DATA``, else ``saliency`` in the shared data folder."""
    env = os.environ.get("CURIOSA_SALIENCY_DATA")
    if env:
        return Path(env)
    from ..paths import shared_data

    return shared_data("saliency")


def pick_images(data_dir: Path, n: int) -> list[Path]:
    """``n`` images: two thirds from ECSSD, the rest from SOD, evenly spaced by name.

    Raises :class:`curiosa.DatasetError` when a folder is missing or holds too few images.
    """
    from ..errors import DatasetError

    if n < 1:
        raise DatasetError(f"need at least one image, got --images {n}")
    exts = {".jpg", ".jpeg", ".png", ".bmp"}
    n_sod = n // 3
    wanted = (("ECSSD", n - n_sod), ("SOD", n_sod))
    out: list[Path] = []
    for name, k in wanted:
        if k == 0:
            continue
        folder = Path(data_dir) / name / "images"
        if not folder.is_dir():
            raise DatasetError(f"benchmark images not found: {folder} is not a folder")
        files = sorted(p for p in folder.iterdir() if p.suffix.lower() in exts)
        if len(files) < k:
            raise DatasetError(f"{folder} holds {len(files)} image(s), the run needs {k}")
        step = len(files) / k
        out.extend(files[int(i * step)] for i in range(k))
    return out


# --------------------------------------------------------------------------------------
# methods
# --------------------------------------------------------------------------------------


@dataclass
class Method:
    """A timed callable: ``fn(*setup(image))`` is timed, ``setup`` is not."""

    name: str
    group: str  # "curiosa-default", "curiosa-thesis", "saliency", "segmentation", "pipeline"
    label: str
    setup: Callable
    fn: Callable


def _methods() -> list[Method]:
    from .. import extract_objects, peers
    from ..color import sirgb_and_saturation
    from ..config import resolve_config
    from ..extraction import fragments_from_map
    from ..saliency import saliency_from_channels
    from ..segmentation import segment_channels

    methods: list[Method] = []
    for cname in CONFIG_NAMES:
        cfg = resolve_config(cname)
        group = f"curiosa-{cname}"

        def chans(img, cfg=cfg):
            return (*sirgb_and_saturation(img), P, cfg)

        def sal_labels(img, cfg=cfg):
            th, ph, lu, sa = sirgb_and_saturation(img)
            sal = saliency_from_channels(th, ph, lu, sa, P, cfg)[0]
            return img, segment_channels(th, ph, lu, cfg), sal, cfg

        select = fragments_from_map

        methods += [
            Method(f"curiosa.{cname}.sirgb", group, "siRGB + saturation", lambda i: (i,),
                   sirgb_and_saturation),
            Method(f"curiosa.{cname}.saliency", group, "saliency map (from channels)", chans,
                   lambda t, f, lu, s, p, c: saliency_from_channels(t, f, lu, s, p, c)),
            Method(f"curiosa.{cname}.segmentation", group, "segmentation (from channels)",
                   lambda i, cfg=cfg: (*sirgb_and_saturation(i)[:3], cfg), segment_channels),
            Method(f"curiosa.{cname}.extraction", group, "extraction (given map + labels)",
                   sal_labels, select),
            Method(f"curiosa.{cname}.whole", group, "whole: extract_objects", lambda i: (i,),
                   lambda i, cname=cname: extract_objects(i, P, config=cname)),
        ]
    for name, fn in peers.PEERS.items():
        methods.append(Method(f"peer.{name}", "saliency", peers.LABELS[name],
                              lambda i: (i,), fn))
    methods += [
        Method("seg.felzenszwalb", "segmentation", peers.LABELS["felzenszwalb"],
               lambda i: (i,), peers.felzenszwalb),
        Method("seg.slic", "segmentation", peers.LABELS["slic"], lambda i: (i,), peers.slic),
        Method("seg.meanshift_filter", "segmentation",
               "mean-shift filtering (cv2.pyrMeanShiftFiltering)", lambda i: (i,),
               peers.mean_shift_filter),
        Method("pipeline.ft_meanshift", "pipeline",
               "FT map + mean-shift extraction (thesis's peer)", lambda i: (i,),
               lambda i: peers.segment_threshold(i, peers.frequency_tuned(i), "meanshift")),
    ]
    return methods


def _limit_threads() -> None:
    import cv2
    import numba

    cv2.setNumThreads(1)
    numba.set_num_threads(1)


def _load_resized(paths: list[str], size: tuple[int, int]):
    import cv2

    from ..io import load_image

    return [
        cv2.resize(load_image(p), size, interpolation=cv2.INTER_AREA) for p in paths
    ]


def _time_worker(job: dict) -> dict:
    """Child process: time every method on every image at every size."""
    import gc

    import numpy as np
    from tqdm import tqdm

    _limit_threads()
    methods = _methods()
    if job.get("only"):
        methods = [m for m in methods if any(m.name.startswith(o) for o in job["only"])]
    repeats = int(job["repeats"])
    results: dict[str, dict] = {
        m.name: {"group": m.group, "label": m.label, "sizes": {}} for m in methods
    }
    total = len(job["sizes"]) * len(job["images"]) * len(methods)
    bar = tqdm(total=total, desc="bench speed", unit="run", disable=job.get("quiet", False),
               file=sys.stderr, dynamic_ncols=True)
    for w, h in job["sizes"]:
        key = f"{w}x{h}"
        imgs = _load_resized(job["images"], (w, h))
        per: dict[str, list] = {m.name: [] for m in methods}
        for path, img in zip(job["images"], imgs, strict=True):
            for m in methods:
                bar.set_postfix_str(f"{key} {m.name}", refresh=False)
                args = m.setup(img)
                m.fn(*args)  # warm-up: JIT, caches
                gc.collect()
                gc.disable()
                ts = np.empty(repeats, np.float64)
                try:
                    for r in range(repeats):
                        t0 = time.perf_counter_ns()
                        m.fn(*args)
                        ts[r] = (time.perf_counter_ns() - t0) / 1e6
                finally:
                    gc.enable()
                per[m.name].append(
                    {
                        "image": Path(path).name,
                        "dataset": Path(path).parent.parent.name,
                        "median_ms": float(np.median(ts)),
                        "p10_ms": float(np.percentile(ts, 10)),
                        "p90_ms": float(np.percentile(ts, 90)),
                        "min_ms": float(ts.min()),
                    }
                )
                bar.update(1)
        for m in methods:
            meds = np.array([r["median_ms"] for r in per[m.name]])
            results[m.name]["sizes"][key] = {
                "median_ms": float(np.median(meds)),
                "p10_ms": float(np.percentile(meds, 10)),
                "p90_ms": float(np.percentile(meds, 90)),
                "mean_ms": float(meds.mean()),
                "min_ms": float(np.median([r["min_ms"] for r in per[m.name]])),
                "per_image": per[m.name],
            }
    bar.close()
    return results


def _read_status(field: str) -> float | None:
    """A ``VmRSS``/``VmHWM`` figure of this process in MB, or None off Linux."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _reset_hwm() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _memory_pipeline_names() -> list[str]:
    return [f"curiosa.{c}.whole" for c in CONFIG_NAMES] + ["pipeline.ft_meanshift"]


def _memory_pipelines() -> dict[str, Callable]:
    from .. import extract_objects, peers

    runs: dict[str, Callable] = {
        f"curiosa.{c}.whole": (lambda i, c=c: extract_objects(i, P, config=c))
        for c in CONFIG_NAMES
    }
    runs["pipeline.ft_meanshift"] = lambda i: peers.segment_threshold(
        i, peers.frequency_tuned(i), "meanshift"
    )
    return runs


def _memory_worker(job: dict) -> dict:
    """Child process: peak extra memory of 640x480 runs of one pipeline."""
    import gc
    import tracemalloc

    _limit_threads()
    imgs = _load_resized(job["images"], (640, 480))
    fn = _memory_pipelines()[job["pipeline"]]
    traced, rss = [], []
    for img in imgs:
        fn(img)  # warm-up
        gc.collect()
        tracemalloc.start()
        tracemalloc.reset_peak()
        base_traced = tracemalloc.get_traced_memory()[0]
        ok = _reset_hwm()
        base_rss = _read_status("VmRSS")
        res = fn(img)
        peak_traced = tracemalloc.get_traced_memory()[1]
        hwm = _read_status("VmHWM")
        tracemalloc.stop()
        del res
        traced.append((peak_traced - base_traced) / 2**20)
        if ok and hwm is not None and base_rss is not None:
            rss.append(max(0.0, hwm - base_rss))
    return {
        "tracemalloc_peak_mb": max(traced),
        "rss_hwm_delta_mb": max(rss) if rss else None,
        "images": len(imgs),
    }


# glibc keeps freed blocks and raises its mmap threshold dynamically, so memory freed by
# the warm-up would be reused unseen; fixed thresholds make every large block a fresh
# mapping, so the RSS high-water mark shows the run's real peak.
MALLOC_ENV = {"MALLOC_MMAP_THRESHOLD_": "131072", "MALLOC_TRIM_THRESHOLD_": "131072"}


def _child(mode: str, job: dict, quiet: bool) -> dict:
    """Run a worker in a fresh ``python -m curiosa.bench.speed`` with one-thread pools."""
    env = dict(os.environ)
    env.update(THREAD_ENV)
    if mode == "memory":
        env.update(MALLOC_ENV)
    with tempfile.TemporaryDirectory(prefix="curiosa-bench-") as tmp:
        jpath = Path(tmp) / "job.json"
        rpath = Path(tmp) / "result.json"
        jpath.write_text(json.dumps(job))
        cmd = [sys.executable, "-m", "curiosa.bench.speed", mode, str(jpath), str(rpath)]
        proc = subprocess.run(cmd, env=env, cwd=str(REPO_ROOT),
                              stdout=subprocess.DEVNULL if quiet else None)
        if proc.returncode != 0 or not rpath.exists():
            raise RuntimeError(f"benchmark worker '{mode}' failed (exit {proc.returncode})")
        return json.loads(rpath.read_text())


# --------------------------------------------------------------------------------------
# machine info, report
# --------------------------------------------------------------------------------------


def machine_info() -> dict:
    """CPU, OS, Python and library versions, load, git commit."""
    import cv2
    import numba
    import numpy
    import scipy
    import skimage

    from .. import __version__

    cpu = platform.processor() or "?"
    mhz = None
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                elif line.startswith("cpu MHz") and mhz is None:
                    mhz = float(line.split(":", 1)[1])
    except OSError:
        pass
    try:
        commit = subprocess.run(
            ["git", "-C", str(REPO_ROOT), "rev-parse", "--short", "HEAD"],
            capture_output=True, text=True, check=False,
        ).stdout.strip()
        dirty = bool(subprocess.run(
            ["git", "-C", str(REPO_ROOT), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, check=False,
        ).stdout.strip())
    except OSError:
        commit, dirty = "", False
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        affinity = os.cpu_count()
    return {
        "cpu": cpu,
        "cpu_mhz": mhz,
        "logical_cpus": os.cpu_count(),
        "cpus_available": affinity,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": {
            "curiosa": __version__,
            "numpy": numpy.__version__,
            "opencv": cv2.__version__,
            "scikit-image": skimage.__version__,
            "numba": numba.__version__,
            "scipy": scipy.__version__,
        },
        "git_commit": commit + ("+dirty" if dirty else ""),
        "nice": os.nice(0),
        "loadavg": list(os.getloadavg()),
        "threads": dict(THREAD_ENV, cv2="1", numba="1"),
    }


def _fmt(ms: float) -> str:
    if ms >= 100:
        return f"{ms:.0f}"
    if ms >= 10:
        return f"{ms:.1f}"
    return f"{ms:.2f}"


def summarize(results: dict, memory: dict | None) -> dict:
    """Targets and ratios from the raw timings."""
    summary: dict[str, dict] = {}
    ft_ms = results.get("pipeline.ft_meanshift", {}).get("sizes", {})
    for cname in CONFIG_NAMES:
        whole = results.get(f"curiosa.{cname}.whole", {}).get("sizes", {})
        s: dict[str, object] = {}
        for key in whole:
            s[f"whole_{key}_ms"] = whole[key]["median_ms"]
            s[f"best_run_{key}_ms"] = whole[key].get("min_ms", whole[key]["median_ms"])
            if key in ft_ms:
                s[f"speedup_vs_ft_meanshift_{key}"] = ft_ms[key]["median_ms"] / max(
                    whole[key]["median_ms"], 1e-9
                )
            stages = sum(
                results[f"curiosa.{cname}.{st}"]["sizes"][key]["median_ms"]
                for st in ("sirgb", "saliency", "segmentation", "extraction")
                if f"curiosa.{cname}.{st}" in results
            )
            s[f"sum_of_stages_{key}_ms"] = stages
        if memory and f"curiosa.{cname}.whole" in memory:
            mem = memory[f"curiosa.{cname}.whole"]
            vals = [v for v in (mem["tracemalloc_peak_mb"], mem["rss_hwm_delta_mb"]) if v]
            s["peak_extra_memory_640x480_mb"] = max(vals) if vals else None
        s["meets"] = _meets(s)
        summary[cname] = s
    return summary


def _meets(s: dict) -> dict:
    m = {}
    if "whole_320x240_ms" in s:
        m["whole_320x240"] = s["whole_320x240_ms"] <= TARGETS["whole_320x240_ms"]
    if "whole_640x480_ms" in s:
        m["whole_640x480"] = s["whole_640x480_ms"] <= TARGETS["whole_640x480_ms"]
    sp = [v for k, v in s.items() if k.startswith("speedup_vs_ft_meanshift_")]
    if sp:
        m["speedup_vs_ft_meanshift"] = min(sp) >= TARGETS["speedup_vs_ft_meanshift"]
    if s.get("peak_extra_memory_640x480_mb") is not None:
        m["peak_extra_memory_640x480"] = (
            s["peak_extra_memory_640x480_mb"] <= TARGETS["peak_extra_memory_640x480_mb"]
        )
    return m


def render_markdown(report: dict) -> str:
    """The markdown table of a speed report (``speed.json`` contents)."""
    res = report["results"]
    sizes = [f"{w}x{h}" for w, h in report["protocol"]["sizes"]]
    info = report["machine"]
    proto = report["protocol"]
    ref = res["curiosa.default.whole"]["sizes"]
    lines = [
        "# curiosa speed benchmark",
        "",
        f"Generated by `curiosa bench speed` on {report['date_utc']} (commit "
        f"`{info['git_commit'] or '?'}`).",
        "",
        f"- Machine: {info['cpu']}, {info['logical_cpus']} logical CPUs (shared; run under "
        f"`nice` {info['nice']}), 1-min load average {info['loadavg'][0]:.1f} at start and "
        f"{info.get('loadavg_end', [float('nan')])[0]:.1f} at the end; "
        f"{info['platform']}; Python {info['python']}; "
        + ", ".join(f"{k} {v}" for k, v in info["versions"].items())
        + ".",
        f"- Images: {len(proto['images'])} real image(s) "
        f"({', '.join(sorted({p.split('/')[-3] for p in proto['images']}))}) resized to "
        + " and ".join(sizes)
        + " (cv2.INTER_AREA).",
        f"- One thread (cv2, numba, BLAS/OpenMP pools set to 1); each method called once "
        f"untimed per image (warm-up, JIT), then {proto['repeats']} timed runs; a figure is "
        "the median over images of the per-image median, in ms; p10–p90 over images in "
        "brackets. curiosa at p = 0.4.",
        f"- Wall time of the run: {proto.get('wall_time_s', 0) / 60:.0f} min.",
        "- Ratio columns: the method's time divided by curiosa's whole extraction "
        "(`default` configuration) at the same size; > 1 means slower than curiosa.",
        "",
    ]
    lines += ["## Targets (issue 2)", ""]
    lines += ["| target | goal | default | thesis |", "|---|---|---|---|"]
    summ = report["summary"]

    def cell(cname, key, fmt, good):
        v = summ[cname].get(key)
        if v is None:
            return "n/a"
        text = f"{fmt(v)} {'✅' if good(v) else '❌'}"
        if key.startswith("whole_"):
            best = summ[cname].get(key.replace("whole_", "best_run_"))
            if best is not None:
                text += f" (fastest run {best:.1f} ms)"
        return text

    rows = [
        ("whole extraction 320x240", "≤ 10 ms", "whole_320x240_ms", lambda v: f"{v:.1f} ms",
         lambda v: v <= TARGETS["whole_320x240_ms"]),
        ("whole extraction 640x480", "≤ 40 ms", "whole_640x480_ms", lambda v: f"{v:.1f} ms",
         lambda v: v <= TARGETS["whole_640x480_ms"]),
    ]
    for size in sizes:
        rows.append((f"speed-up vs FT + mean-shift extraction, {size}", "≥ 20×",
                     f"speedup_vs_ft_meanshift_{size}", lambda v: f"{v:.1f}×",
                     lambda v: v >= TARGETS["speedup_vs_ft_meanshift"]))
    rows.append(("peak extra memory, 640x480 frame", "≤ 50 MB",
                 "peak_extra_memory_640x480_mb", lambda v: f"{v:.1f} MB",
                 lambda v: v <= TARGETS["peak_extra_memory_640x480_mb"]))
    for title, goal, key, fmt, good in rows:
        if any(key in summ[c] for c in CONFIG_NAMES):
            lines.append(
                f"| {title} | {goal} | {cell('default', key, fmt, good)} | "
                f"{cell('thesis', key, fmt, good)} |"
            )
    lines += [
        "",
        "Medians are what the targets are judged on; the fastest run (median over images "
        "of each image's fastest of the timed runs) shows the cost with the least "
        "interference from other processes on this shared machine. The speed-up is FT + "
        "mean-shift extraction's median over curiosa's median at the same size.",
        "",
        "Thesis (2012, Intel i5 2.25 GHz, 320x240): curiosa 100 ms; FT map 45 ms + "
        "mean-shift extraction 2900 ms.",
        "",
        "## Times per method (ms)",
        "",
        "| group | method | " + " | ".join(f"{s} median [p10–p90]" for s in sizes)
        + " | " + " | ".join(f"× curiosa {s}" for s in sizes) + " |",
        "|---|---|" + "---|" * (2 * len(sizes)),
    ]
    for name, r in res.items():
        cells = []
        ratios = []
        for s in sizes:
            st = r["sizes"].get(s)
            if st is None:
                cells.append("n/a")
                ratios.append("n/a")
                continue
            cells.append(f"{_fmt(st['median_ms'])} [{_fmt(st['p10_ms'])}–{_fmt(st['p90_ms'])}]")
            ratios.append(f"{st['median_ms'] / max(ref[s]['median_ms'], 1e-9):.2f}")
        lines.append(f"| {r['group']} | {r['label']} (`{name}`) | " + " | ".join(cells)
                     + " | " + " | ".join(ratios) + " |")
    mem = report.get("memory")
    if mem:
        lines += [
            "",
            "## Peak extra memory of one 640x480 run (MB)",
            "",
            "Fresh process per pipeline, after warm-up; max over the first 3 images. "
            "tracemalloc sees numpy's allocations; the RSS high-water mark (VmHWM after "
            "resetting it, minus VmRSS "
            "before, glibc mmap/trim thresholds fixed at 128 kB so freed memory is not "
            "reused unseen) also sees numba's and OpenCV's.",
            "",
            "| pipeline | tracemalloc peak | RSS high-water delta |",
            "|---|---|---|",
        ]
        for name, m in mem.items():
            rss = m["rss_hwm_delta_mb"]
            lines.append(f"| `{name}` | {m['tracemalloc_peak_mb']:.1f} | "
                         f"{'n/a' if rss is None else f'{rss:.1f}'} |")
    lines += ["", "![ms per method](speed.png)", ""]
    return "\n".join(lines)


def render_chart(report: dict, path: Path) -> None:
    """Horizontal bar chart of the median ms per method and size (log scale)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    res = report["results"]
    sizes = [f"{w}x{h}" for w, h in report["protocol"]["sizes"]]
    names = list(res)
    colours = {"curiosa-default": "#1f77b4", "curiosa-thesis": "#6baed6",
               "saliency": "#ff7f0e", "segmentation": "#2ca02c", "pipeline": "#d62728"}
    fig, ax = plt.subplots(figsize=(10, 0.42 * len(names) * len(sizes) / 1.6 + 1.5))
    y = np.arange(len(names))
    hbar = 0.8 / len(sizes)
    for k, s in enumerate(sizes):
        vals = [res[n]["sizes"].get(s, {}).get("median_ms", np.nan) for n in names]
        cols = [colours.get(res[n]["group"], "grey") for n in names]
        ax.barh(y + k * hbar, vals, height=hbar, color=cols, alpha=1.0 if k else 0.55,
                edgecolor="black", linewidth=0.3)
        for yi, v in zip(y + k * hbar, vals, strict=True):
            if np.isfinite(v):
                ax.text(v * 1.05, yi, f"{_fmt(v)} ({s})", va="center", fontsize=6)
    ax.set_yticks(y + hbar * (len(sizes) - 1) / 2)
    ax.set_yticklabels(names, fontsize=7)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("median ms per image, one thread (light bars: first size, dark: second)")
    for t, ls in ((TARGETS["whole_320x240_ms"], ":"), (TARGETS["whole_640x480_ms"], "--")):
        ax.axvline(t, color="black", linestyle=ls, linewidth=0.8)
    ax.set_title("curiosa bench speed: " + ", ".join(sizes)
                 + " (dotted/dashed: 10/40 ms targets)", fontsize=9)
    ax.grid(axis="x", which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(
    out_dir: Path | str = REPO_ROOT / "bench" / "results",
    n_images: int = 15,
    repeats: int = 20,
    data_dir: Path | str | None = None,
    sizes: tuple[tuple[int, int], ...] = SIZES,
    memory: bool = True,
    quiet: bool = False,
    only: list[str] | None = None,
) -> dict:
    """Run the speed benchmark and write ``speed.json``, ``speed.md`` and ``speed.png``.

    Parameters
    ----------
    out_dir : path
        Folder for the results (created).
    n_images : int
        Number of real images (two thirds ECSSD, one third SOD).
    repeats : int
        Timed runs per image, method and size (the issue asks for >= 20).
    data_dir : path, optional
        Folder holding ``ECSSD/images`` and ``SOD/images``; default
        :func:`default_data_dir`.
    sizes : tuple of (width, height)
    memory : bool
        Also measure peak extra memory at 640x480.
    quiet : bool
        No progress bar.
    only : list of str, optional
        Time only methods whose name starts with one of these (e.g. ``["curiosa."]``).

    Returns
    -------
    dict
        The report written to ``speed.json``.
    """
    images = pick_images(Path(data_dir) if data_dir else default_data_dir(), n_images)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    info = machine_info()
    job = {"images": [str(p) for p in images], "sizes": [list(s) for s in sizes],
           "repeats": int(repeats), "quiet": quiet, "only": only}
    t0 = time.time()
    results = _child("time", job, quiet)
    mem = None
    if memory:
        few = job["images"][: min(3, len(images))]
        mem = {name: _child("memory", {"images": few, "pipeline": name}, quiet)
               for name in _memory_pipeline_names()}
    info["loadavg_end"] = list(os.getloadavg())
    report = {
        "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": info,
        "protocol": {
            "images": job["images"],
            "sizes": [list(s) for s in sizes],
            "repeats": int(repeats),
            "warmup_calls": 1,
            "p": P,
            "statistic": "median over images of the per-image median of `repeats` runs; "
            "p10/p90 over images",
            "wall_time_s": round(time.time() - t0, 1),
        },
        "targets": TARGETS,
        "thesis_2012": THESIS_2012,
        "results": results,
        "memory": mem,
    }
    report["summary"] = summarize(results, mem)
    (out / "speed.json").write_text(json.dumps(report, indent=1))
    if "curiosa.default.whole" in results:
        (out / "speed.md").write_text(render_markdown(report))
        render_chart(report, out / "speed.png")
    return report


def _main(argv: list[str]) -> int:
    if len(argv) == 3 and argv[0] in ("time", "memory"):
        job = json.loads(Path(argv[1]).read_text())
        res = _time_worker(job) if argv[0] == "time" else _memory_worker(job)
        Path(argv[2]).write_text(json.dumps(res))
        return 0
    print("use `curiosa bench speed`; this entry point runs the benchmark's workers",
          file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
