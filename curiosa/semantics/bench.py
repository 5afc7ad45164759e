"""``curiosa learn-words`` / ``curiosa bench semantics``: every colour-naming experiment.

:func:`run` computes (on the 38 tagged COIL-100 training objects):

1. exact-set accuracy and per-word precision / recall by repeated 5-fold
   cross-validation, for the learner (configs ``default`` and ``thesis``) and the
   baselines (co-occurrence counting, nearest centroid), colour words and warm / cool /
   neutral;
2. how impertinent features are kept from producing words, measured: every feature names
   its word (thesis), a fixed 5 % area share, learned per-word shares, learned shares +
   reject option;
3. the learning curve of Fig. 38 (learner and nearest-centroid baseline);
4. fit time of the 38 objects on one core (BLAS limited to one thread);
5. the WCS chart named by the learners fitted on all 38 objects (Fig. 36);
6. descriptions of the untagged objects (``tags-excluded.csv``: never scored);
7. the ablations of the default learner: features and views, the EM refinement's ridge,
   Gaussians per word (``components``, also on a second split), how the GA scores a
   belief.

Results go to ``OUT/semantics.json``, ``OUT/semantics.md``, ``OUT/semantics_curve.png``,
``OUT/semantics_wcs.png``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .baselines import CentroidBaseline, CooccurrenceBaseline, MixtureBaseline, PrototypeOracle
from .coil import (
    COIL_FEATURES,
    COLOUR_WORDS,
    default_coil_dir,
    feature_space,
    object_features,
)
from .experiments import (
    CoilData,
    cross_validate,
    fit_on,
    learning_curve,
    plot_learning_curve,
    resubstitution,
    tag_visibility,
    view_split,
    wcs_chart,
)
from .learner import LEARNER_CONFIGS, WordLearner

TARGETS = {
    "colour_exact": 0.91,
    "curve_1": 0.38,
    "curve_6": 0.80,
    "temperature_exact": 0.96,
    "fit_38_seconds": 10.0,
}


# Mute words (off in both configs, measured no better): the scoring table's variant.
MUTE = dict(support=1, useful=0.5)

# Row names of the main table used elsewhere in the report.
DEFAULT = "learner (default)"
NO_EM = "learner (default without the EM refinement)"
MIXTURE = "mixture by EM, no GA (the refinement from a uniform start)"

# A second cross-validation split (seed, repeats) for the variants whose gain on the
# first split is within the split-to-split spread.
SECOND_SPLIT = (7, 10)


def _learner(config: str = "default", **kw) -> Callable[[int], WordLearner]:
    return lambda seed=0: WordLearner(config, seed=seed, **kw)



def _colour_variants(variants: dict, default_row: dict, folds: int, repeats: int, log,
                     label: str, width: int) -> dict:
    """Exact-set accuracy (colour words, cross-validation) of WordLearner variants.

    ``variants`` maps a row name to ``(data, WordLearner keyword arguments)``; the row
    whose name ends with "(default)" is the main table's ``default_row``, not re-run.
    """
    out = {}
    for name, (d, kw) in variants.items():
        if name.endswith("(default)"):
            r = default_row
        else:
            r = cross_validate(lambda kw=kw: WordLearner(seed=0, **kw), d, "colour", folds,
                               repeats)
            log(f"{label}: {name:{width}s} {100 * r['exact']:.1f} %")
        out[name] = {"exact": r["exact"], "exact_sd": r["exact_sd"]}
    return out

def run(
    out: str | Path,
    *,
    runs: int = 10,
    folds: int = 5,
    repeats: int = 5,
    exposures: int = 13,
    quick: bool = False,
    coil_dir: str | Path | None = None,
    log: Callable[[str], None] = print,
) -> tuple[dict, dict[str, WordLearner]]:
    """Run the experiments; returns (results, {"colour": learner, "temperature": ...})
    fitted on all tagged objects."""
    from threadpoolctl import threadpool_limits

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if quick:
        runs, repeats, exposures = min(runs, 2), 1, min(exposures, 6)
    t_all = time.perf_counter()
    with threadpool_limits(1):
        data = CoilData.load(coil_dir)
        thesis_data = CoilData.load(coil_dir, features="thesis")
        log(f"features of {len(data.objects)} objects in {data.seconds:.1f} s")
        res: dict = {
            "protocol": {
                "objects": len(data.objects),
                "folds": folds,
                "repeats": repeats,
                "curve_runs": runs,
                "exposures": exposures,
                "features_per_object": float(
                    np.mean([len(v[0]) for v in data.features.values()])
                ),
                "feature_seconds": data.seconds,
                "machine": platform.processor() or platform.machine(),
                # fit times depend on what else runs: record the load at the start
                "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
                "cpus": os.cpu_count(),
            },
            "targets": TARGETS,
        }
        # The baselines get the default learner's features and description rule, so that
        # only the way features are linked to words differs.
        rule = LEARNER_CONFIGS["default"]["views"]
        fs = COIL_FEATURES["default"]
        models = {
            DEFAULT: lambda: _learner("default")(0),
            NO_EM: lambda: _learner("default", refine=None)(0),
            "learner (thesis)": lambda: _learner("thesis")(0),
            "co-occurrence counting": lambda: CooccurrenceBaseline(views=rule),
            "nearest centroid": lambda: CentroidBaseline(views=rule),
            MIXTURE: lambda: MixtureBaseline(views=rule),
        }
        models["hand-made belief (oracle, not a learner)"] = lambda: PrototypeOracle(
            views=rule, space=lambda lab: feature_space(lab, fs["space"], fs["k_l"])
        )
        cv: dict = {"colour": {}, "temperature": {}}
        for task in ("colour", "temperature"):
            for name, mk in models.items():
                if task == "temperature" and name.startswith("hand-made"):
                    continue
                if task == "temperature" and name == "learner (thesis)" and quick:
                    continue
                d = thesis_data if name == "learner (thesis)" else data
                r = cross_validate(mk, d, task, folds, repeats)
                cv[task][name] = r
                log(f"{task:11s} {name:24s} exact {100 * r['exact']:.1f} %"
                    f"  fit {r['fit_seconds']:.2f} s")
        res["cv"] = cv
        res["ceiling"] = _ceiling(models, data, coil_dir, folds, 2 if quick else 5, log)
        variants = {
            "every feature names its word (thesis rule)": dict(
                learn_thresholds=False, min_share=0.0, reject=None
            ),
            "fixed 5 % area share": dict(learn_thresholds=False, min_share=0.05, reject=None),
            "learned per-word area share (default)": dict(),
            "learned share + reject option (p = 0.999)": dict(reject=0.999),
        }
        imp = {}
        for name, kw in variants.items():
            r = cross_validate(lambda kw=kw: WordLearner(seed=0, **kw), data, "colour", folds,
                               repeats)
            imp[name] = {"exact": r["exact"], "exact_sd": r["exact_sd"],
                         "per_word": r["per_word"]}
            log(f"impertinent: {name:45s} {100 * r['exact']:.1f} %")
        res["impertinent"] = imp
        # What each change of the default features / rule brings (same learner).
        ablation = {
            "CIELAB, views pooled (the previous default)": (
                thesis_data, dict(views="pool")),
            "shading-normalised, views pooled (default)": (data, dict()),
            "shading-normalised, majority of views": (data, dict(views="majority")),
            "shading-normalised, learned fraction of views": (data, dict(views="learned")),
        }
        default_row = cv["colour"][DEFAULT]
        res["ablation"] = _colour_variants(
            ablation, default_row, folds, repeats, log, "features", 50
        )
        # The ridge of the EM refinement (shrink, a fraction of the features' variance).
        ridge = {}
        for sh in (0.0, 0.1, 0.2, 0.3):
            row = {}
            for task in ("colour", "temperature"):
                if sh == LEARNER_CONFIGS["default"]["shrink"]:
                    r = cv[task][DEFAULT]
                else:
                    r = cross_validate(lambda sh=sh: WordLearner(seed=0, shrink=sh), data,
                                       task, folds, repeats)
                    log(f"ridge: shrink = {sh:.1f} {task:11s} {100 * r['exact']:.1f} %")
                row[task] = {"exact": r["exact"], "exact_sd": r["exact_sd"]}
            ridge[f"{sh:.1f}"] = row
        res["ridge"] = ridge
        # Gaussians per refined word (components): 1 (default), BIC, or fixed; 1 and BIC
        # on a second split too.
        runs_c = [(c, 0, repeats, "") for c in (1, "bic", 2, 3)] + [
            (c, *SECOND_SPLIT, ", second split") for c in (1, "bic")]
        if quick:
            runs_c = [r for r in runs_c if r[0] in (1, "bic") and not r[3]]
        comps: dict = {}
        for c, cv_seed, reps, split in runs_c:
            row = comps.setdefault(str(c), {})
            for task in ("colour", "temperature"):
                if c == 1 and not split:
                    r = cv[task][DEFAULT]
                else:
                    r = cross_validate(lambda c=c: WordLearner(seed=0, components=c), data,
                                       task, folds, reps, seed=cv_seed)
                    log(f"components = {c}{split} {task:11s} {100 * r['exact']:.1f} %")
                row[task + split] = {"exact": r["exact"], "exact_sd": r["exact_sd"]}
        res["components"] = comps
        res["second_split"] = list(SECOND_SPLIT)
        # How the GA scores a belief (issue 5: the evolved beliefs overfit the training
        # tags), the beliefs described as they are (no EM refinement, which would wash
        # out what the fitness chose): the default row is the main table's no-EM row;
        # GA seeds 1 and 2 show the spread.
        scoring = {
            "training observations, arithmetic margin (thesis fitness)": dict(
                score="train", log_margin=False),
            "training observations, geometric margin": dict(score="train"),
            "held-out observations, arithmetic margin": dict(log_margin=False),
            "held-out observations, geometric margin (default)": dict(),
            "default + consistency term (λ = 0.25)": dict(consistency=0.25),
            "default + description by elimination": dict(explain_away=True),
            "default + mute words (support = 1, useful = 0.5)": dict(**MUTE),
            "default + mute words by support only (support = 1)": dict(support=1),
            "default + mute words by useful area only (useful = 0.5)": dict(useful=0.5),
            "default + setting rare look-alike words aside (set_aside = 2, sessions 10-12)":
                dict(set_aside=2),
        }
        sco = _colour_variants(
            {name: (data, {**kw, "refine": None}) for name, kw in scoring.items()},
            cv["colour"][NO_EM], folds, repeats, log, "scoring", 60,
        )
        if not quick:
            for s in (1, 2):
                for name, kw in (("thesis fitness",
                                  dict(score="train", log_margin=False, refine=None)),
                                 ("default without EM", dict(refine=None)),
                                 ("default without EM, set_aside = 2",
                                  dict(set_aside=2, refine=None)),
                                 ("default (with EM)", dict())):
                    r = cross_validate(lambda kw=kw, s=s: WordLearner(seed=s, **kw), data,
                                       "colour", folds, repeats)
                    sco[f"{name}, GA seed {s}"] = {"exact": r["exact"],
                                                   "exact_sd": r["exact_sd"]}
                    log(f"scoring: {name}, GA seed {s}: {100 * r['exact']:.1f} %")
        res["scoring"] = sco
        curves = {}
        for name, mk in {
            DEFAULT: _learner("default"),
            "learner (default, set_aside = 2)": _learner("default", set_aside=2),
            NO_EM: _learner("default", refine=None),
            "learner (default without EM, set_aside = 2: sessions 10-12)": _learner(
                "default", refine=None, set_aside=2),
            MIXTURE: lambda seed=0: MixtureBaseline(),
            "nearest centroid": lambda seed=0: CentroidBaseline(),
        }.items():
            curves[name] = learning_curve(mk, data, exposures, runs)
            c = curves[name]
            log(f"curve {name}: " + " ".join(f"{100 * m:.0f}" for m in c["mean"]))
        res["curve"] = curves
        plot_learning_curve(curves, out / "semantics_curve.png")
        final: dict[str, WordLearner] = {}
        timing = {}
        every = range(len(data.objects))
        for task in ("colour", "temperature"):
            best = math.inf
            for _ in range(1 if quick else 3):
                wl, dt = fit_on(lambda: WordLearner("default", seed=0), data, every, task)
                best = min(best, dt)
            final[task] = wl
            timing[task] = {"fit_seconds": best, "fitness": wl.fitness_,
                            "generations": len(wl.history_) - 1,
                            "evaluations": wl.evaluations_}
            log(f"fit {task} on {len(data.objects)} objects: {best:.2f} s (one core)")
        for name, mk in (("co-occurrence counting", CooccurrenceBaseline),
                         ("nearest centroid", CentroidBaseline),
                         ("mixture by EM, no GA", MixtureBaseline)):
            timing[name] = {"fit_seconds": fit_on(mk, data, every, "colour")[1]}
        res["timing"] = timing
        # how many Gaussians BIC gives each word, fitted on all tagged objects
        res["components_fitted"] = {}
        for task in ("colour", "temperature"):
            wl, _ = fit_on(lambda: WordLearner("default", seed=0, components="bic"), data,
                            every, task)
            owner = getattr(wl.classifier_, "owner_", np.arange(len(wl.words_)))
            n = np.bincount(owner, minlength=len(wl.words_))
            res["components_fitted"][task] = dict(zip(wl.words_, n.tolist(), strict=True))
        res["history"] = final["colour"].history_
        _, names = wcs_chart(
            {"colour words": final["colour"], "warm / cool / neutral": final["temperature"]},
            out / "semantics_wcs.png",
            space=fs["space"],
            k_l=fs["k_l"],
        )
        res["wcs"] = {}
        for k, v in names.items():
            u, cnt = np.unique([n or "-" for n in v], return_counts=True)
            res["wcs"][k] = {str(a): int(b) for a, b in zip(u, cnt, strict=True)}
        res["untagged"] = _describe_untagged(final, coil_dir)
        res["meanings"] = {w: final["colour"].meaning(w) for w in final["colour"].words_}
        res["questions"] = [q.text for q in final["colour"].questions()]
    res["seconds"] = time.perf_counter() - t_all
    (out / "semantics.json").write_text(json.dumps(res, indent=1, default=_json_default))
    (out / "semantics.md").write_text(markdown(res))
    return res, final


def _ceiling(models: dict, data: CoilData, coil_dir, folds: int, repeats: int,
             log) -> dict:
    """What these tags, images and features allow: resubstitution (fitted on every
    object, the same objects described), the thesis's wording of the split (images in
    halves, views of every object on both sides), and for the objects the default
    learner misdescribes even after learning them, the share of their pixels in each
    word's colour window."""
    out: dict = {"resubstitution": {}, "view_split": {}}
    for task in ("colour", "temperature"):
        for name in (DEFAULT, MIXTURE, "hand-made belief (oracle, not a learner)"):
            if task == "temperature" and name.startswith("hand-made"):
                continue
            r = resubstitution(models[name], data, task)
            out["resubstitution"].setdefault(name, {})[task] = r
            log(f"resubstitution {task:11s} {name:24s} {100 * r['exact']:.1f} %")
        for unit in ("object", "image"):
            r = view_split(models[DEFAULT], task, unit, repeats, coil_dir=coil_dir)
            out["view_split"].setdefault(unit, {})[task] = r
            log(f"views split in halves, per {unit}, {task}: {100 * r['exact']:.1f} %")
    # the same learner on features read from the pixels instead of the segments' means
    pix = CoilData.load_pixels(coil_dir)
    out["pixels"] = {}
    for task in ("colour", "temperature"):
        r = resubstitution(models[DEFAULT], pix, task)
        c = cross_validate(models[DEFAULT], pix, task, folds, repeats)
        out["pixels"][task] = {"resubstitution": r, "exact": c["exact"],
                               "exact_sd": c["exact_sd"]}
        log(f"pixel features {task:11s} resubstitution {100 * r['exact']:.1f} %, "
            f"cross-validation {100 * c['exact']:.1f} %")
    wrong = sorted({e[0] for task in ("colour", "temperature")
                    for e in out["resubstitution"][DEFAULT][task]["errors"]})
    tags = {o.number: o for o in data.objects}
    vis = tag_visibility([o.number for o in data.objects], coil_dir=coil_dir)
    out["windows"] = _window_oracle(data, vis)
    log(f"resubstitution colour      colour windows, best share per word "
        f"{100 * out['windows']['exact']:.1f} %")
    out["visibility"] = [
        {"object": n, "tags": list(tags[n].words("colour")),
         "said": next((e[2] for e in out["resubstitution"][DEFAULT]["colour"]["errors"]
                       if e[0] == n), list(tags[n].words("colour"))),
         "shares": vis[n]}
        for n in wrong
    ]
    return out


def _window_oracle(data: CoilData, vis: dict[int, dict[str, float]]) -> dict:
    """Resubstitution of the simplest reading of the pixels: a word is said when the
    share of the object's pixels in its colour window reaches a threshold, the threshold
    of each word chosen on all objects to misdescribe the fewest (an oracle)."""
    words = list(COLOUR_WORDS)
    share = np.array([[vis[o.number][w] for w in words] for o in data.objects])
    tagged = np.array([[w in o.words("colour") for w in words] for o in data.objects])
    said = np.zeros_like(tagged)
    per_word = {}
    for j, w in enumerate(words):
        cands = np.unique(np.concatenate([[0.0, np.inf], share[:, j]]))
        errs = [int(np.sum((share[:, j] >= t) != tagged[:, j])) for t in cands]
        t = cands[int(np.argmin(errs))]
        said[:, j] = share[:, j] >= t
        per_word[w] = {"threshold": float(t) if np.isfinite(t) else None,
                       "errors": min(errs),
                       "tagged": int(tagged[:, j].sum())}
    exact = np.all(said == tagged, axis=1)
    return {"exact": float(exact.mean()), "per_word": per_word, "objects": len(exact),
            "wrong": [o.number for o, e in zip(data.objects, exact, strict=True) if not e]}


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, set):
        return sorted(o)
    raise TypeError(type(o))


def _describe_untagged(final: dict[str, WordLearner], coil_dir=None) -> list[dict]:
    d = Path(coil_dir) if coil_dir is not None else default_coil_dir()
    f = d / "tags-excluded.csv"
    if not f.is_file():
        return []
    out = []
    with f.open(newline="") as fh:
        for row in csv.DictReader(fh):
            num = int(row["object"])
            try:
                x, w = object_features(num, coil_dir=d)
            except Exception:  # noqa: BLE001 - a missing view is not fatal here
                continue
            out.append({
                "object": num,
                "why not tagged": row.get("why not tagged", ""),
                "colour": [t for t, _ in final["colour"].describe(x, w)],
                "temperature": [t for t, _ in final["temperature"].describe(x, w)],
            })
    return out


def _ceiling_markdown(ce: dict) -> list[str]:
    rs, vs = ce["resubstitution"], ce["view_split"]
    L = ["## What these tags, images and features allow", "",
         "Cross-validation asks for objects never seen. Easier protocols and two oracles "
         "show how much of the gap to the thesis is generalisation and how much is in "
         "the tags and features. *Resubstitution*: fitted on all 38 objects (12 views "
         "each), the same objects described. *Features from the pixels* "
         "(`curiosa.semantics.coil.pixel_features`): the object's pixels binned and "
         "merged into colour clusters instead of the segments' means, so that a thin "
         "print keeps its own colour. *Views split in halves*: the thesis's wording of "
         "§4.6.1 (\"the available images of objects were divided randomly into two "
         "equally large sets\"): the 456 images split at random, every object having "
         "views on both sides; per object (its learning views one observation, its "
         "test views one description) or per image (every view observed and described "
         "on its own); default learner, "
         f"{next(iter(vs.values()))['colour']['repeats']} random splits.", "",
         "| protocol | model | colour words | warm / cool / neutral |",
         "| --- | --- | --- | --- |"]
    for name, row in rs.items():
        t = row.get("temperature")
        L.append(f"| resubstitution | {name} | {_pct(row['colour']['exact'])} | "
                 f"{_pct(t['exact']) if t else '–'} |")
    px = ce.get("pixels")
    if px:
        L.append(f"| resubstitution | {DEFAULT}, features from the pixels "
                 f"(`pixel_features`) | {_pct(px['colour']['resubstitution']['exact'])} | "
                 f"{_pct(px['temperature']['resubstitution']['exact'])} |")
        L.append(f"| cross-validation (as above) | {DEFAULT}, features from the pixels | "
                 f"{_pct(px['colour']['exact'])} ± {100 * px['colour']['exact_sd']:.1f} | "
                 f"{_pct(px['temperature']['exact'])} ± "
                 f"{100 * px['temperature']['exact_sd']:.1f} |")
    wo = ce.get("windows")
    if wo:
        L.append("| resubstitution | colour windows written by hand, the best share "
                 f"threshold per word (oracle) | {_pct(wo['exact'])} | – |")
    for unit, row in vs.items():
        L.append(f"| views split in halves, per {unit} | {DEFAULT} | "
                 f"{_pct(row['colour']['exact'])} ± {100 * row['colour']['exact_sd']:.1f} | "
                 f"{_pct(row['temperature']['exact'])} ± "
                 f"{100 * row['temperature']['exact_sd']:.1f} |")
    words = list(next(iter(ce["visibility"]), {}).get("shares", {}))
    L += ["", "The objects the default learner misdescribes after learning them "
          "(resubstitution, colour words or temperature), and what their pixels show: "
          "the largest share over the annotator's views (0°, 120°, 240°) of the object's "
          "pixels whose own CIELAB colour lies in each word's window "
          "(`curiosa.semantics.coil.WORD_WINDOWS`: black L* < 30 and C* < 20; gray "
          "30-70, C* < 12; white above 70, C* < 15; red, yellow, green, blue by hue "
          "angle with chroma above 20 / 30 / 10 / 10; the shaded side of a white object "
          "counts as gray). Tagged colours in bold.", "",
          "| object | tags | said (colour, resubstitution) | " + " | ".join(words) + " |",
          "| --- | --- | --- | " + " | ".join("---:" for _ in words) + " |"]
    for v in ce["visibility"]:
        cells = [(f"**{100 * v['shares'][w]:.1f}**" if w in v["tags"]
                  else f"{100 * v['shares'][w]:.1f}") for w in words]
        L.append(f"| {v['object']} | {' '.join(v['tags'])} | {' '.join(v['said'])} | "
                 + " | ".join(cells) + " |")
    if wo:
        hard = [f"{w}: {v['errors']} objects wrong at the best threshold "
                f"({v['tagged']} tagged {w}"
                + ("; best is never to say it" if v["threshold"] is None else "") + ")"
                for w, v in wo["per_word"].items() if v["errors"]]
        worst = max(v["errors"] for v in wo["per_word"].values())
        L += ["", "The words whose tags no threshold on the share of their colour's pixels "
              "reproduces (the window oracle above, on all 38 objects): "
              + "; ".join(hard) + f". Whatever the thresholds, at least {worst} objects "
              "are then misdescribed on one word alone: such a rule cannot describe more "
              f"than {_pct(1 - worst / wo['objects'])} of the {wo['objects']} objects "
              "exactly, even on the objects it was fitted to."]
    return L + [""]


def _pct(x: float) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f} %"


def markdown(res: dict) -> str:
    """The human-readable report."""
    p = res["protocol"]
    L = ["# Word-meaning learning: colour names on COIL-100 (thesis §4.6.1)", ""]
    L += [
        f"{p['objects']} tagged training objects (`tags-train.csv`), 12 views each "
        f"(every 30°), {p['features_per_object']:.1f} colour features per object on average; "
        f"accuracy by {p['repeats']} × {p['folds']}-fold cross-validation over objects "
        "(the held-out test objects are not available to this run). "
        "Exact = the object's set of words equals its tags. Produced by "
        "`curiosa bench semantics`.",
        "",
        "**Features** (`curiosa/semantics/coil.py`, issue 5). Thesis: the CIELAB mean of "
        "every segment of every view, all views pooled into colour clusters (ΔE < 8) "
        "weighted by area. Default: (1) *shading-normalised* colours: `a*`, `b*` divided "
        "by the lightness (`a' = a* · 76 / (max(L*, 30) + 16)`): dimming a surface "
        "scales `L* + 16` and `a*`, `b*` alike (CIELAB's cube root), so the shaded side "
        "of a yellow or red object keeps its chromaticity and only `L*` moves; (2) "
        "`L*` at half weight (`L* / 2`, the parametric factor k_L = 2 of CIE94 / "
        "CIEDE2000), because shading moves `L*` of one surface by 40 units (a white mug "
        "spans `L*` 40-85); (3) the turntable seen through holes (a handle: `L* < 13`, "
        "`C* < 6`, not touching the border) is background too; (4) each cluster keeps "
        "its area *per view*, so a rule may describe every view on its own. "
        "**Description rule** (default): all views pooled, a word is said "
        "when its features cover at least its learned share of the object's area "
        "(threshold at the geometric mean of the widest gap). "
        "Describing each view separately and saying the words of the majority of views "
        "(or of a learned fraction of them) was measured worse (table below): the tutor "
        "names a colour seen in one view only (the apple on one side of obj45's mug). "
        "The baselines and the hand-made belief get the default features and the same "
        "rule.",
        "",
        "## Exact-set accuracy",
        "",
        "| model | colour words | warm / cool / neutral | fit (s, per fold) |",
        "| --- | --- | --- | --- |",
    ]
    cv = res["cv"]
    for name in cv["colour"]:
        c = cv["colour"][name]
        t = cv["temperature"].get(name)
        L.append(
            f"| {name} | {_pct(c['exact'])} ± {100 * c['exact_sd']:.1f} | "
            f"{_pct(t['exact']) + ' ± ' + format(100 * t['exact_sd'], '.1f') if t else '–'} | "
            f"{c['fit_seconds']:.2f} |"
        )
    L += ["", "The hand-made belief gives every feature to the nearest of seven CIELAB "
          "prototypes written by hand (mapped into the feature space) among the words "
          "said with it; it shows what these features, tags and description rule allow "
          "with a sensible belief (a belief fitted to the training tags can still do "
          "better or worse on held-out objects).", ""]
    L += ["", f"Thesis: 91 % (colours), 96 % (temperature). Targets: "
          f"{_pct(TARGETS['colour_exact'])}, {_pct(TARGETS['temperature_exact'])}.", ""]
    if res.get("ceiling"):
        L += _ceiling_markdown(res["ceiling"])
    L += ["## Per-word precision / recall (colour words, cross-validation)", "",
          "| word | support | " + " | ".join(cv["colour"]) + " |",
          "| --- | --- | " + " | ".join("---" for _ in cv["colour"]) + " |"]
    words = list(next(iter(cv["colour"].values()))["per_word"])
    for w in words:
        cells = []
        for name in cv["colour"]:
            pw = cv["colour"][name]["per_word"][w]
            cells.append(f"{_pct(pw['precision'])} / {_pct(pw['recall'])}")
        sup = next(iter(cv["colour"].values()))["per_word"][w]["support"]
        L.append(f"| {w} | {sup} | " + " | ".join(cells) + " |")
    if res.get("ablation"):
        L += ["", "## Features and description rule of the default learner", "",
              "Same learner (default config), colour words, cross-validation:", "",
              "| features, rule | exact |", "| --- | --- |"]
        for name, r in res["ablation"].items():
            L.append(f"| {name} | {_pct(r['exact'])} ± {100 * r['exact_sd']:.1f} |")
    if res.get("ridge"):
        L += ["", "## The EM refinement of the default learner", "",
              "After the GA, the default learner refines its word models by "
              "expectation-maximisation over every feature of the tagged observations, "
              "each shared among the words said with it, starting from the GA's belief "
              "(`refine=\"em\"`, `curiosa.semantics.mixture_words`): full-covariance "
              "Gaussians, priors by weight, a ridge of `shrink` times the features' mean "
              "variance added to every covariance; the share thresholds are learned again "
              "from the refined descriptions. The belief leaves out the features it does "
              "not assign and fits narrow Gaussians to the few features of one object; the "
              "refined words use every feature and are broad. The main table's "
              f"\"{MIXTURE}\" row runs the same EM from a uniform start, without the GA. "
              "Cross-validation as above, by ridge:", "",
              "| shrink | colour words | warm / cool / neutral |", "| --- | --- | --- |"]
        for name, r in res["ridge"].items():
            L.append(f"| {name} | {_pct(r['colour']['exact'])} ± "
                     f"{100 * r['colour']['exact_sd']:.1f} | "
                     f"{_pct(r['temperature']['exact'])} ± "
                     f"{100 * r['temperature']['exact_sd']:.1f} |")
    if res.get("components"):
        L += ["", "## Gaussians per word", "",
              "The refined word models with several Gaussians per word (`components`, "
              "`curiosa.semantics.mixture_words`): after the one-Gaussian EM, the features "
              "each word wins are split by a Gaussian mixture, the number of Gaussians "
              "either fixed or chosen per word by the Bayesian information criterion "
              "(`bic`, 1-3), and EM runs again over the components. Both configurations "
              "keep one Gaussian per word. Cross-validation as above, and on a second "
              f"split ({res['second_split'][1]} × {p['folds']}-fold, seed "
              f"{res['second_split'][0]}), because results move from split to split:",
              "",
              "| Gaussians per word | colour words | warm / cool / neutral | colour words, "
              "second split | warm / cool / neutral, second split |",
              "| --- | --- | --- | --- | --- |"]
        for name, r in res["components"].items():
            cells = [f"{_pct(r[t]['exact'])} ± {100 * r[t]['exact_sd']:.1f}" if t in r
                     else "–" for t in ("colour", "temperature", "colour, second split",
                                        "temperature, second split")]
            label = {"1": "1 (default)", "bic": "BIC, 1-3 per word"}.get(name, name)
            L.append(f"| {label} | " + " | ".join(cells) + " |")
        fitted = res.get("components_fitted", {})
        if fitted:
            L += ["", "Gaussians BIC gives each word, fitted on all tagged objects: " + "; ".join(
                ", ".join(f"{w} {n}" for w, n in v.items()) for v in fitted.values()) + "."]
    if res.get("scoring"):
        L += ["", "## How a belief is scored (default learner, GA fitness)", "",
              "The GA's beliefs described as they are, without the EM refinement (which "
              "would wash out what the fitness chose), except where a row says so.", "",
              "Thesis fitness: the classifier fitted on a belief describes the observations "
              "it was fitted on. Held-out: each training observation is described by the "
              "classifier fitted without its own features (closed form, same cost), and "
              "the per-word share thresholds are learned from these descriptions, so a "
              "belief is rewarded for meanings that carry over to other objects. "
              "Geometric margin: a learned threshold sits at the geometric mean of the "
              "widest gap between shares with and without the word (held-out shares of a "
              "secondary colour are 2-15 %). Mute words (off by default): a word said rightly "
              "on fewer than `support` = 1 training observations, or with less than "
              "`useful` = 50 % of the area it wins lying in descriptions that rightly say "
              "it, names nothing: its features go to the next most probable word (a "
              "\"black\" learned from the yellow of obj79 no longer steals the yellow of "
              "new objects; a \"gray\" learned from shaded white no longer steals white) "
              "and the learner asks for more examples instead. Set aside (`set_aside` = 2, "
              "the default of sessions 10-12, off since the EM refinement): a word heard "
              "on at most two training observations whose "
              "meaning lies within a Bhattacharyya distance of 3 of a word heard at least "
              "twice as often is left out and the search run again without it, so its "
              "features go to the words that explain them elsewhere. Colour words, "
              "cross-validation, GA seed 0 unless stated:", "", "| scoring | exact |",
              "| --- | --- |"]
        for name, r in res["scoring"].items():
            L.append(f"| {name} | {_pct(r['exact'])} ± {100 * r['exact_sd']:.1f} |")
    L += ["", "## Keeping impertinent features from producing words", "",
          "Same learner, only the description rule changes (colour words, "
          "cross-validation):", "", "| rule | exact |", "| --- | --- |"]
    for name, r in res["impertinent"].items():
        L.append(f"| {name} | {_pct(r['exact'])} ± {100 * r['exact_sd']:.1f} |")
    L += ["", "## Learning curve (Fig. 38)", "",
          f"{p['curve_runs']} runs; each run splits the objects in half (pool / test); "
          "n exposures = objects drawn from the pool until every colour is seen n times "
          "(capped by the pool: black and gray tag two objects each, so about one per "
          "pool).", "", "![learning curve](semantics_curve.png)", "",
          "| exposures | " + " | ".join(res["curve"]) + " | objects used |",
          "| --- | " + " | ".join("---" for _ in res["curve"]) + " | --- |"]
    first = next(iter(res["curve"].values()))
    for i, e in enumerate(first["exposures"]):
        cells = [
            f"{100 * c['mean'][i]:.1f} ± {100 * c['sd'][i]:.1f}" for c in res["curve"].values()
        ]
        L.append(f"| {e} | " + " | ".join(cells) + f" | {first['train_size'][i]:.1f} |")
    L += ["", "Thesis: 38 % after one exposure, ~80 % after 5–6, towards 90 % at 13.", ""]
    tm = res["timing"]
    L += ["## Fit time (38 objects, one core)", "", "| model | seconds |", "| --- | --- |"]
    for name, t in tm.items():
        L.append(f"| {name} | {t['fit_seconds']:.2f} |")
    la = p.get("load_average")
    if la:
        L += ["", f"Measured while the machine's load average was {la[0]:.1f} on "
              f"{p.get('cpus')} cores (other jobs running): compare times within one run."]
    L += ["", f"Target: < {TARGETS['fit_38_seconds']:.0f} s.", "",
          "## World Color Survey chart (Fig. 36)", "", "![WCS](semantics_wcs.png)", ""]
    for k, v in res["wcs"].items():
        L.append(f"- {k}: " + ", ".join(f"{a} {b}" for a, b in sorted(v.items())))
    L += ["", "## Targets", "", "| target | reached | goal |", "| --- | --- | --- |"]
    d = cv["colour"][DEFAULT]["exact"]
    c = res["curve"][DEFAULT]["mean"]
    tmp = cv["temperature"][DEFAULT]["exact"]
    rows = [
        ("colour exact-set", d, TARGETS["colour_exact"]),
        ("after 1 exposure", c[0], TARGETS["curve_1"]),
        ("after 6 exposures", c[5] if len(c) > 5 else float("nan"), TARGETS["curve_6"]),
        ("warm / cool / neutral", tmp, TARGETS["temperature_exact"]),
    ]
    for name, v, g in rows:
        L.append(f"| {name} | {_pct(v)} | ≥ {_pct(g)} |")
    L.append(f"| fit 38 objects | {tm['colour']['fit_seconds']:.2f} s | < 10 s |")
    L += ["", "## Untagged objects described (not scored)", "",
          "| object | why not tagged | colour words | temperature |", "| --- | --- | --- | --- |"]
    for u in res["untagged"]:
        L.append(f"| {u['object']} | {u['why not tagged']} | {' '.join(u['colour'])} | "
                 f"{' '.join(u['temperature'])} |")
    L += ["", "## What the learner would ask", ""]
    L += [f"- {q}" for q in res["questions"]] or ["- nothing"]
    errs = cv["colour"][DEFAULT]["errors"]
    L += ["", "## Cross-validation errors of the default learner (first repeat)", "",
          "| object | tags | said |", "| --- | --- | --- |"]
    L += [f"| {o} | {' '.join(t)} | {' '.join(s) or '(nothing)'} |" for o, t, s in errs]
    L += ["", "Several sensors at once (§4.5, generated scenes): see "
          "[semantics_sensors.md](semantics_sensors.md).", "",
          f"Total run time {res['seconds']:.0f} s.", ""]
    return "\n".join(L)
