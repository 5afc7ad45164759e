"""The learning loop's cost: ``curiosa bench loop``.

What ``curiosa learn-objects`` costs per frame and in RAM over a long run, on the learning
frames of ``curiosa bench objects`` (COIL-100 views composited into photographs,
:func:`curiosa.objects_bench.bench_scenes`; 20 objects, 108 frames each, shown one
object after the other as a tutor would), through :class:`curiosa.learning.ObjectLearner`
with ``learn-objects``'s defaults (``robot-mbd``, its grouping thresholds, a detector per
group of 5 fragments, the 33 ms detection budget).

For each keypoint method (SIFT, the thesis's kind, and the fast "lite" ones) a learner
starts from an empty memory in a temporary folder and takes the frames in order, in a
process of its own (its resident set is then its own), after a warm-up of three frames
on another memory (numba compiles its kernels at their first call); the methods run one
after the other (the load average is recorded). Per frame: the wall-clock milliseconds of
the step's three stages (:class:`curiosa.learning.StepResult`: detection, extraction,
grouping and learning) and the step's CPU time; every ``sample`` frames, the resident set
(``VmRSS``), the groups and the detectors. At the end: the memory file's size and the
time to reopen it (:class:`curiosa.memory.Memory` and the learner's detectors). With
``cascade=True`` the learner also trains a Viola–Jones cascade per set of linked groups,
each training cut at ``cascade_seconds`` (the loop's default is 90 s), off the loop on
``cascade_workers`` worker processes (as ``learn-objects``; 0: inside the frames, which
then wait for them), and keeps :data:`curiosa.learning.CASCADE_FRAMES` recent frames for their
negatives. Cascades trained that briefly have few stages and pass many windows, so such
a run's detection costs more per frame than the loop's. Detection quality is not measured
here: that is ``curiosa bench objects``.

Writes ``loop.md``, ``loop.json`` and ``loop.png`` (ms per frame and RSS along the run).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import platform
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from ..errors import ParameterError

__all__ = ["run_loop_bench"]

METHODS = ("sift", "lite")
LEARN_VIEWS = 108  # learning frames per object, as in ``curiosa bench objects``
WARM_UP_FRAMES = 3  # untimed, on a memory of their own (the last learning frames)
STAGES = ("detect", "extract", "learn")


def _rss_mb() -> float:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def _run_one(job: tuple) -> dict:
    """One method's run, in a process of its own (see :func:`run_loop_bench`)."""
    from tqdm import tqdm

    from ..grouping import grouper_for
    from ..learning import LOOP_CASCADE_PARAMS, ObjectLearner
    from ..memory import Memory
    from ..objects_bench import bench_scenes

    (scene_args, frames, method, cascade, cascade_seconds, cascade_workers, sample, folder,
     progress) = job
    folder = Path(folder)
    _, _, _, learn_scenes, _, _ = bench_scenes(*scene_args)
    n_frames = len(learn_scenes) if frames is None else min(int(frames), len(learn_scenes))
    path = folder / f"loop-{method}.mem"
    params = {"max_training_time": cascade_seconds} if cascade else None
    # warm-up on a throwaway memory: numba compiles the extraction's and the method's
    # kernels at their first call, which is not what a long run costs per frame
    with Memory(folder / f"warm-{method}.mem", new_grouper=grouper_for("robot-mbd")) as mem:
        warm = ObjectLearner(mem, min_members=1, method=method, config="robot-mbd")
        for k in range(min(WARM_UP_FRAMES, len(learn_scenes))):
            warm.step(learn_scenes[-1 - k][0].image, f"warm{k}")
        del warm
    stage_ms = np.zeros((n_frames, 3))
    cpu_ms = np.zeros(n_frames)
    samples = []
    rss0 = _rss_mb()
    with Memory(path, new_grouper=grouper_for("robot-mbd")) as mem:
        learner = ObjectLearner(mem, method=method, config="robot-mbd", cascade=cascade,
                                cascade_params=params, cascade_workers=cascade_workers)
        bar = tqdm(range(n_frames), desc=f"loop, {method}", disable=not progress,
                   unit="frame")
        queued_at: dict[frozenset, int] = {}  # a set of groups -> frame first queued
        lags: list[int] = []  # frames from a set's queueing to its cascade's storing
        for k in bar:
            scene, _ = learn_scenes[k]
            before = {g: id(c) for g, c in learner.cascades.items()}
            t = time.process_time()
            r = learner.step(scene.image, f"learn{k}")
            cpu_ms[k] = (time.process_time() - t) * 1000.0
            stage_ms[k] = (r.ms_detect, r.ms_extract, r.ms_learn)
            if cascade:
                _cascade_lags(learner, k, before, queued_at, lags)
            if (k + 1) % sample == 0 or k + 1 == n_frames:
                samples.append({"frames": k + 1, "rss_mb": round(_rss_mb(), 1),
                                "groups": len(mem.grouper),
                                "detectors": len(learner.detector),
                                "cascades": len(learner.cascades),
                                "cascades_training": len(learner.cascades_training_),
                                "cascades_queued": len(learner.cascades_waiting_),
                                "frames_held": len(learner.frames_)})
        # not waited for: what the run trained in its own time (the rest is queued again
        # when the memory is reopened)
        t_end = time.perf_counter()
        stored_at_end = learner.finish(wait=False)
        finish_s = time.perf_counter() - t_end
        n_cascades = len(learner.cascades)
        n_groups, n_det = len(mem.grouper), len(learner.detector)
        n_fragments = sum(len(g) for g in mem.grouper.groups_)
    del learner
    t = time.perf_counter()
    with Memory(path) as mem:
        again = ObjectLearner(mem, method=method, config="robot-mbd", cascade=cascade,
                              cascade_params=params)
        reopened = (len(mem.grouper), len(again.detector))
    reopen_s = time.perf_counter() - t
    if reopened != (n_groups, n_det):
        raise RuntimeError(f"reopened memory has {reopened} groups and detectors, "
                           f"not {(n_groups, n_det)}")
    last = slice(max(0, n_frames - n_frames // 4), n_frames)  # the last quarter
    size_mb = sum(p.stat().st_size for p in folder.glob(f"{path.name}*")) / 2**20
    return {
        "method": method,
        "frames": n_frames,
        "groups": n_groups,
        "fragments": n_fragments,
        "detectors": n_det,
        "ms_per_frame": {s: round(float(stage_ms[:, i].mean()), 2)
                         for i, s in enumerate(STAGES)},
        "ms_per_frame_last_quarter": {s: round(float(stage_ms[last, i].mean()), 2)
                                      for i, s in enumerate(STAGES)},
        "cpu_ms_per_frame": round(float(cpu_ms.mean()), 2),
        "cpu_ms_per_frame_last_quarter": round(float(cpu_ms[last].mean()), 2),
        "cpu_ms_p95": round(float(np.percentile(cpu_ms, 95)), 2),
        "rss_start_mb": round(rss0, 1),
        "rss_growth_mb": round(max(s["rss_mb"] for s in samples) - rss0, 1),
        "samples": samples,
        "memory_file_mb": round(size_mb, 1),
        "reopen_s": round(reopen_s, 2),
        "cascade": cascade,
        "cascade_workers": cascade_workers if cascade else None,
        "cascades": n_cascades,
        "cascades_stored_at_end": stored_at_end,
        "cascade_lag_frames": ({"stored": len(lags), "mean": round(float(np.mean(lags)), 1),
                                "median": float(np.median(lags)), "max": int(max(lags))}
                               if lags else None),
        "finish_s": round(finish_s, 2),
        "cascade_params": {**LOOP_CASCADE_PARAMS, **(params or {})} if cascade else None,
        "_stage_ms": stage_ms,
    }


def _cascade_lags(learner, k: int, before: dict, queued_at: dict, lags: list) -> None:
    """After frame ``k``: note the sets newly queued or in training, and for each cascade
    stored in this frame the frames since its set (or a set it grew from) was first
    queued (0 when it was trained inside the frame that made it due)."""
    for s in learner.cascades_waiting_ + learner.cascades_training_:
        queued_at.setdefault(s, k)
    for g, c in learner.cascades.items():
        if before.get(g) == id(c):
            continue
        served = [s for s in queued_at if g in s]
        lags.append(k - min((queued_at[s] for s in served), default=k))
        for s in served:
            del queued_at[s]


def _plot(path: Path, runs: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    colours = {"detect": "tab:blue", "extract": "tab:orange", "learn": "tab:green"}
    styles = ["-", "--", ":"]
    for r, ls in zip(runs, styles, strict=False):
        ms = r["_stage_ms"]
        w = max(1, min(50, len(ms) // 10))
        kern = np.ones(w) / w
        x = np.arange(len(ms) - w + 1) + w
        for i, s in enumerate(STAGES):
            a.plot(x, np.convolve(ms[:, i], kern, "valid"), ls, color=colours[s],
                   label=f"{r['method']}: {s}")
        b.plot([s["frames"] for s in r["samples"]],
               [s["rss_mb"] - r["rss_start_mb"] for s in r["samples"]], ls, color="k",
               label=r["method"])
    a.set(xlabel="frame", ylabel=f"ms per frame (running mean of {w})",
          title="the learning loop's stages")
    a.legend(fontsize=7)
    b.set(xlabel="frame", ylabel="RSS growth (MB)", title="resident memory")
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _cascade_text(p: dict) -> str:
    if not p["cascade"]:
        return "; no cascades"
    how = (f"trained off the loop on {p['cascade_workers']} worker process(es), not "
           "waited for at the end" if p.get("cascade_workers") else "trained inside the "
           "frames")
    return f"; cascades on, each training cut at {p['cascade_seconds']:g} s, {how}"


def _markdown(res: dict) -> str:
    p = res["protocol"]
    runs = res["runs"]
    lines = [
        "# The learning loop's cost (`curiosa bench loop`)",
        "",
        f"{p['frames']} learning frames of `curiosa bench objects` (seed {p['seed']}: COIL-100 "
        "views composited into photographs, 320 x 240, one object after the other), each "
        "through `ObjectLearner.step` with `learn-objects`'s defaults (`robot-mbd`, a "
        "detector per group of 5 fragments, the 33 ms detection budget)"
        + _cascade_text(p) + ". Protocol: `curiosa/bench/loop.py` docstring.",
        "",
        f"- machine: {res['machine']}; total {res['seconds']} s.",
        "",
        "| measure | " + " | ".join(r["method"] for r in runs) + " |",
        "|---|" + "---:|" * len(runs),
    ]

    def row(name, fn):
        lines.append(f"| {name} | " + " | ".join(str(fn(r)) for r in runs) + " |")

    for s in STAGES:
        row(f"ms per frame, {s} (mean / last quarter)",
            lambda r, s=s: f"{r['ms_per_frame'][s]} / {r['ms_per_frame_last_quarter'][s]}")
    row("CPU ms per frame, whole step (mean / last quarter / p95)",
        lambda r: f"{r['cpu_ms_per_frame']} / {r['cpu_ms_per_frame_last_quarter']} / "
                  f"{r['cpu_ms_p95']}")
    row("groups / fragments / detectors at the end",
        lambda r: f"{r['groups']} / {r['fragments']} / {r['detectors']}")
    if p["cascade"]:
        row("cascades at the end / still training or queued",
            lambda r: f"{r['cascades']} / {r['samples'][-1]['cascades_training']} + "
                      f"{r['samples'][-1]['cascades_queued']}")
        row("frames from a set's queueing to its cascade (stored: mean / median / max)",
            lambda r: "–" if not r["cascade_lag_frames"] else
            "{stored}: {mean} / {median:g} / {max}".format(**r["cascade_lag_frames"]))
    row("RSS growth over the run (MB)", lambda r: r["rss_growth_mb"])
    row("memory file (MB)", lambda r: r["memory_file_mb"])
    row("reopen the memory and its detectors (s)", lambda r: r["reopen_s"])
    if len(runs) > 1:
        base = runs[0]
        lines += ["", f"CPU per frame against {base['method']}: " + ", ".join(
            f"{r['method']} x{r['cpu_ms_per_frame'] / max(base['cpu_ms_per_frame'], 1e-9):.2f}"
            for r in runs[1:]) + "."]
    lines += ["", "![the loop along the run](loop.png)", "",
              f"Re-run: `{res['rerun']}`", ""]
    return "\n".join(lines)


def run_loop_bench(coil, backgrounds, seed: int = 0, frames: int | None = None,
                   methods=METHODS, cascade: bool = False, cascade_seconds: float = 5.0,
                   cascade_workers: int = 1, sample: int = 50, out="bench/results",
                   progress: bool = True,
                   n_objects: int = 20, learn_views: int = LEARN_VIEWS) -> dict:
    """Run the loop benchmark (module docstring); write ``loop.md``, ``loop.json`` and
    ``loop.png`` to ``out`` and return the results.

    Parameters
    ----------
    coil : path
        The COIL-100 folder.
    backgrounds : list of path
        Saliency dataset folders (``images/`` and ``masks/``) for the backgrounds.
    seed : int, default 0
        The scenes' seed (``curiosa bench objects --seed``).
    frames : int or None
        Learning frames taken, in order (None: all 2,160).
    methods : sequence of {"sift", "lite", "orb"}
        The learners' keypoint methods, one run each.
    cascade : bool, default False
        Also train the loop's cascades, each for at most ``cascade_seconds``.
    cascade_workers : int, default 1
        With ``cascade``: worker processes training the cascades off the loop
        (:class:`curiosa.learning.ObjectLearner`'s ``cascade_workers``, as
        ``learn-objects``); 0 trains them inside the frames. The cascades still training
        at the end are not waited for.
    sample : int, default 50
        Frames between two samples of the resident set.
    n_objects, learn_views : int, default 20 and 108
        The objects shown and the frames per object (``bench_scenes``; for quick checks).
    """
    from ..objects_bench import coil_learn_angles

    methods = tuple(methods)
    if not methods or any(m not in ("sift", "lite", "orb") for m in methods):
        raise ParameterError(f"methods must be among sift, lite, orb; got {methods!r}")
    if frames is not None and frames < 1:
        raise ParameterError(f"frames must be >= 1, got {frames!r}")
    if sample < 1:
        raise ParameterError(f"sample must be >= 1, got {sample!r}")
    if cascade_workers < 0:
        raise ParameterError(f"cascade_workers must be >= 0, got {cascade_workers!r}")
    if cascade and not cascade_seconds > 0:
        raise ParameterError(f"cascade_seconds must be > 0, got {cascade_seconds!r}")
    t0 = time.perf_counter()
    scene_args = (coil, backgrounds, n_objects, seed, 0, learn_views)
    coil_learn_angles(learn_views)  # a wrong count is refused here, not in the child
    runs = []
    # each method in a fresh process: its resident set is its own, not what the run
    # before it left to the allocator. Not a multiprocessing.Pool: its daemonic workers
    # may not start the cascades' dask workers.
    ctx = multiprocessing.get_context("spawn")
    with tempfile.TemporaryDirectory(prefix="curiosa-loop-") as tmp:
        for m in methods:
            with ProcessPoolExecutor(1, mp_context=ctx) as pool:
                runs.append(pool.submit(_run_one, (scene_args, frames, m, cascade,
                                                   cascade_seconds, cascade_workers,
                                                   sample, tmp, progress)).result())
    n = runs[0]["frames"]
    rerun = ["curiosa bench loop"]
    if seed:
        rerun.append(f"--seed {seed}")
    if frames is not None:
        rerun.append(f"--frames {n}")
    if methods != METHODS:
        rerun += [f"--method {m}" for m in methods]
    if cascade:
        rerun.append(f"--cascade --cascade-seconds {cascade_seconds:g}")
        if cascade_workers != 1:
            rerun.append(f"--cascade-workers {cascade_workers}")
    import cv2

    res = {
        "protocol": {"seed": seed, "frames": n, "methods": list(methods), "cascade": cascade,
                     "objects": n_objects, "frames_per_object": learn_views,
                     "cascade_seconds": cascade_seconds if cascade else None,
                     "cascade_workers": cascade_workers if cascade else None,
                     "config": "robot-mbd", "sample": sample},
        "runs": runs,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "opencv": cv2.__version__,
                    "load_avg": [round(v, 2) for v in os.getloadavg()]},
        "seconds": round(time.perf_counter() - t0, 1),
        "rerun": " ".join(rerun),
    }
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _plot(out / "loop.png", runs)
    (out / "loop.md").write_text(_markdown(res))
    saved = {**res, "runs": [{k: v for k, v in r.items() if not k.startswith("_")}
                             for r in runs]}
    (out / "loop.json").write_text(json.dumps(saved, indent=1))
    res["summary"] = "; ".join(
        f"{r['method']}: {r['cpu_ms_per_frame']} ms CPU per frame, RSS +{r['rss_growth_mb']} MB"
        for r in runs)
    return res
