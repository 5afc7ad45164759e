"""``curiosa evaluate`` (every method over one dataset) and ``curiosa bench saliency``
(ECSSD test split + SOD, the thesis's table beside ours -> bench/results/saliency.md)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Annotated

import typer

_METHODS_HELP = (
    "Comma-separated rows: curiosa, curiosa-thesis, curiosa-learned, PEER+adaptive, "
    "PEER+meanshift (PEER: ft, sr, fg, hc, rc, mb; a bare PEER means both rows), 'peers', "
    "'curiosa-all', 'all'. Default: every available method."
)


def evaluate_command(
    dataset: Annotated[
        Path,
        typer.Option(
            "--dataset",
            "-d",
            help="Dataset folder with images/ and masks/ (or GT/).",
            show_default=False,
        ),
    ],
    methods: Annotated[str | None, typer.Option(help=_METHODS_HELP)] = None,
    split: Annotated[
        str, typer.Option(help="'test' (90 %: all but every 10th sorted stem), 'train' or 'all'.")
    ] = "test",
    limit: Annotated[
        int | None, typer.Option(help="Only the first N images of the split.", min=1)
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            help="Worker processes of the local dask cluster (default: the number of "
            "cores; 0: run in this process without dask).",
            min=0,
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            help="Address of a running dask scheduler (tcp://host:8786) instead of a local cluster."
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Results folder [default: bench/results/evaluate-<dataset>]."
        ),
    ] = None,
    batch_size: Annotated[int, typer.Option(help="Images per dask task.", min=1)] = 10,
    p: Annotated[
        float, typer.Option(help="Fixed attention scale of the fixed-p curiosa rows.")
    ] = 0.4,
    gallery: Annotated[int, typer.Option(help="Best and worst images shown in the gallery.")] = 6,
    update: Annotated[
        bool,
        typer.Option(
            "--update",
            help="Merge into the results already in --out: the methods "
            "run now replace their rows, the other rows are kept.",
        ),
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Evaluate salient-object methods on a DATASET of images and ground-truth masks.

    Writes results.json (aggregates and per-image thesis P/R/F), results.md (the table),
    pr_curves.png and gallery/index.html (curiosa's best and worst images).
    """
    from ..errors import ParameterError
    from ..evaluation import default_out_dir, evaluate, markdown_table

    if workers and scheduler:
        raise ParameterError("give either --workers or --scheduler, not both")
    out_dir = out if out is not None else default_out_dir(dataset)
    res = evaluate(
        dataset,
        methods,
        split=split,
        limit=limit,
        workers=workers,
        scheduler=scheduler,
        out=out_dir,
        batch_size=batch_size,
        p=p,
        gallery=gallery,
        progress=not quiet,
        update=update,
    )
    s = res.summary
    typer.echo(f"{s['dataset']} {s['split']}: {s['n_images']} images, {s['run']['wall_seconds']} s")
    typer.echo(markdown_table(s))
    for n in s["notes"]:
        typer.secho(f"note: {n}", fg=typer.colors.YELLOW, err=True)
    if s["errors"]:
        typer.secho(
            f"{len(s['errors'])} error(s), first: {s['errors'][0]}",
            fg=typer.colors.YELLOW,
            err=True,
        )
    typer.echo(f"results in {out_dir}/ (results.md, results.json, pr_curves.png, gallery/)")


# Thesis Table 1 and Table 2 (MSRA-B; §3.4.3 and §3.7.1).
THESIS_ROWS = (
    ("fixed p = 0.4, MSRA data-set A (Table 1)", 0.73, 0.75, 0.74),
    ("fixed p = 0.4, MSRA data-set B (Table 1)", 0.75, 0.76, 0.75),
    ("best fixed p, MSRA-B 90 % test (Table 2)", 0.75, 0.76, 0.75),
    ("learned p, MSRA-B 90 % test (Table 2)", 0.87, 0.83, 0.84),
)

BENCH_COMMAND = (
    "nice -n 10 .venv/bin/curiosa bench saliency --data ../shared/data/saliency --workers 2"
)
#: Re-run only curiosa's rows (after tuning), keeping the peers' rows: minutes, not an hour.
UPDATE_COMMAND = BENCH_COMMAND + " --methods curiosa-all --update"


def bench_saliency_command(
    data: Annotated[
        Path,
        typer.Option(help="Folder holding ECSSD/ and SOD/ (env CURIOSA_SALIENCY_DATA)."),
    ] = Path(os.environ.get("CURIOSA_SALIENCY_DATA", "../shared/data/saliency")),
    workers: Annotated[
        int | None, typer.Option(help="Worker processes (default: the number of cores).", min=0)
    ] = None,
    scheduler: Annotated[str | None, typer.Option(help="Address of a dask scheduler.")] = None,
    limit: Annotated[
        int | None, typer.Option(help="Only the first N images of each set (quick runs).", min=1)
    ] = None,
    methods: Annotated[str | None, typer.Option(help=_METHODS_HELP)] = None,
    sod_split: Annotated[
        str, typer.Option(help="Split of SOD to use ('all': nothing is trained on SOD).")
    ] = "all",
    results: Annotated[Path, typer.Option(help="Results folder.")] = Path("bench/results"),
    report_only: Annotated[
        bool,
        typer.Option(
            "--report-only",
            help="Run nothing: rebuild saliency.md/json (and, when --data is there, each "
            "set's results.md, curves and gallery) from the results.json files already there.",
        ),
    ] = False,
    update: Annotated[
        bool,
        typer.Option(
            "--update",
            help="Merge into the existing results: only --methods are "
            "re-run (e.g. --methods curiosa-all after tuning), other rows kept.",
        ),
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """ECSSD test split and SOD through every method; writes bench/results/saliency.md and
    saliency.json (plus evaluate-ECSSD/ and evaluate-SOD/ with curves and galleries)."""
    from ..datasets import load_dataset
    from ..errors import DatasetError, ParameterError
    from ..evaluation import evaluate

    if workers and scheduler:
        raise ParameterError("give either --workers or --scheduler, not both")
    sets = [("ECSSD", "test"), ("SOD", sod_split)]
    if report_only:
        from ..evaluation import EvaluationResult, write_report

        summaries = []
        for name, _ in sets:
            path = results / f"evaluate-{name}" / "results.json"
            if not path.is_file():
                raise DatasetError(f"{path}: no results to report (run without --report-only)")
            summary = json.loads(path.read_text())
            summaries.append(summary)
            if (data / name).is_dir():  # results.md, curves and gallery again
                ds = load_dataset(data / name, name=name, check=False)
                ds = ds.split(summary["split"]).head(summary["limit"])
                if list(ds.stems) != [im["stem"] for im in summary["images"]]:
                    raise DatasetError(
                        f"{data / name}: its {summary['split']} split is not the set of images "
                        f"in {path}; pass the --data the results were made from"
                    )
                write_report(EvaluationResult(summary, path.parent), ds, p=summary["p"])
        md_path, json_path = write_saliency_bench(summaries, results, summaries[0]["limit"])
        typer.echo(f"written {md_path} and {json_path}")
        return
    for name, _ in sets:
        if not (data / name).is_dir():
            raise DatasetError(f"{data / name}: no such dataset folder (set --data)")
    from ..parallel import dask_client

    summaries = []
    with dask_client(workers, scheduler) as client:
        for name, split in sets:
            res = evaluate(
                load_dataset(data / name, name=name),
                methods,
                split=split,
                limit=limit,
                workers=0 if client is None else None,
                client=client,
                out=results / f"evaluate-{name}",
                progress=not quiet,
                update=update,
            )
            summaries.append(res.summary)
    md_path, json_path = write_saliency_bench(summaries, results, limit)
    typer.echo(md_path.read_text())
    typer.echo(f"written {md_path} and {json_path}")


_SIZE_BINS = ((0.0, 0.1), (0.1, 0.2), (0.2, 0.35), (0.35, 0.5), (0.5, 1.01))


def _size_lines(s: dict) -> list[str]:
    """Mean thesis F by ground-truth object area, for curiosa's rows and the best peer."""
    import numpy as np

    m = s["methods"]
    peers = [r for r in s["rows"] if "+" in r]
    rows = [r for r in s["rows"] if r.startswith("curiosa")]
    if peers:
        rows.append(max(peers, key=lambda r: m[r]["thesis"]["f"]))
    if not rows or not s["images"]:
        return []
    g = np.array([im["gt_fraction"] for im in s["images"]])
    head = [
        f"{lo:.2f}–{min(hi, 1.0):.2f} (n={int(((g >= lo) & (g < hi)).sum())})"
        for lo, hi in _SIZE_BINS
    ]
    out = [
        "Thesis F by ground-truth object area (fraction of the image):",
        "",
        "| method | " + " | ".join(head) + " |",
        "|---|" + "---:|" * len(head),
    ]
    for r in rows:
        f = np.array([im["scores"][r]["f"] if r in im["scores"] else np.nan for im in s["images"]])
        cells = []
        for lo, hi in _SIZE_BINS:
            sel = (g >= lo) & (g < hi)
            cells.append(f"{np.nanmean(f[sel]):.3f}" if sel.any() else "–")
        out.append(f"| {r} | " + " | ".join(cells) + " |")
    return out + [""]


def _paired_note(s: dict, ours: str, peer: str, key: str) -> str:
    """", difference +0.007, paired 95 % CI [-0.004, +0.017]" over the images both have."""
    import numpy as np

    from ..metrics import paired_difference

    pairs = [
        (im["scores"][ours][key], im["scores"][peer][key])
        for im in s.get("images", [])
        if ours in im["scores"] and peer in im["scores"] and key in im["scores"][ours]
        and key in im["scores"][peer]
    ]
    if len(pairs) < 2:
        return ""
    a, b = np.array(pairs, np.float64).T
    mean, lo, hi = paired_difference(a, b)
    return f", difference {mean:+.3f}, paired 95 % CI [{lo:+.3f}, {hi:+.3f}]"


def _target_lines(s: dict) -> list[str]:
    """The issue's targets, checked on one dataset's figures."""
    m = s["methods"]
    out = []
    if "curiosa" in m and "curiosa-learned" in m:
        fixed, learned = m["curiosa"]["thesis"]["f"], m["curiosa-learned"]["thesis"]["f"]
        rel = (learned - fixed) / fixed * 100 if fixed > 0 else float("nan")
        out.append(
            f"- learned p vs fixed p = 0.4: thesis F {learned:.3f} vs {fixed:.3f} "
            f"({rel:+.1f} %; the thesis: 0.84 vs 0.75, +11 %)."
        )
    peers = [r for r in s["rows"] if "+" in r]
    ours = [r for r in s["rows"] if r.startswith("curiosa")]
    if peers and ours:
        best_f = max(peers, key=lambda r: m[r]["thesis"]["f"])
        best_mae = min(peers, key=lambda r: m[r]["map"]["mae"])
        for r in ours:
            f, mae = m[r]["thesis"]["f"], m[r]["map"]["mae"]
            out.append(
                f"- {r}: thesis F {f:.3f} vs best peer {best_f} {m[best_f]['thesis']['f']:.3f} "
                f"({'ahead' if f > m[best_f]['thesis']['f'] else 'behind'}"
                f"{_paired_note(s, r, best_f, 'f')}); MAE {mae:.3f} vs "
                f"best peer {best_mae} {m[best_mae]['map']['mae']:.3f} "
                f"({'ahead' if mae < m[best_mae]['map']['mae'] else 'behind'}"
                f"{_paired_note(s, r, best_mae, 'mae')})."
            )
    return out + ([""] if out else [])


def write_saliency_bench(summaries: list[dict], results: Path, limit: int | None):
    """bench/results/saliency.md and saliency.json from evaluation summaries."""
    from ..evaluation import (
        COLUMN_LEGEND,
        FAILURE_LEGEND,
        describe_runs,
        failure_modes,
        failure_table,
        markdown_table,
    )

    results.mkdir(parents=True, exist_ok=True)
    md = [
        "# Salient-object extraction: curiosa and its peers on ECSSD and SOD",
        "",
        "Reproduce everything (about an hour on 2 shared cores; the peers' mean shift is "
        "most of it):",
        "",
        "```",
        BENCH_COMMAND + (f" --limit {limit}" if limit else ""),
        "```",
        "",
        "Re-run only curiosa's rows after a change to its defaults (about 10 minutes; the "
        "peers' rows are kept):",
        "",
        "```",
        UPDATE_COMMAND + (f" --limit {limit}" if limit else ""),
        "```",
        "",
        "The thesis's own benchmark, MSRA-B, is not available here: ECSSD takes its place "
        "with the thesis's protocol (train on every 10th image by sorted name, 10 %; test "
        "on the other 90 %). SOD (300 BSDS images) is used whole: nothing is fitted on it. "
        "curiosa's defaults are being tuned; these figures are re-run with the command "
        "above when they change.",
        "",
        "## The thesis's figures (MSRA-B, not our data)",
        "",
        "| thesis, MSRA-B | P | R | F (α = 0.5) |",
        "|---|---:|---:|---:|",
    ]
    md += [f"| {label} | {pp:.2f} | {r:.2f} | {f:.2f} |" for label, pp, r, f in THESIS_ROWS]
    md += [
        "",
        "Thesis speed: 100 ms per 320×240 image for curiosa (i5, 2.25 GHz); Achanta's FT: 45 "
        "ms for the map + 2900 ms of mean-shift segmentation to get objects.",
        "",
    ]
    for s in summaries:
        md += [
            f"## {s['dataset']}, {s['split']} split: {s['n_images']} images"
            + (f" (first {s['limit']} only)" if s["limit"] else ""),
            "",
            describe_runs(s) + f" Mean ground-truth area {s['mean_gt_fraction']:.3f} of the image.",
            "",
            markdown_table(s),
            "",
        ]
        ms = {r: m["ms_per_image"] for r, m in s["methods"].items()}
        if "ft+meanshift" in ms:
            md += [
                f"Speed against the thesis's peer pipeline (FT map + mean shift, "
                f"{ms['ft+meanshift']:.0f} ms/image here): "
                + ", ".join(
                    f"{r} {ms['ft+meanshift'] / ms[r]:.1f}× faster"
                    for r in s["rows"]
                    if r.startswith("curiosa") and ms[r] > 0
                )
                + ".",
                "",
            ]
        md += _target_lines(s)
        md += _size_lines(s)
        md += ["Failure modes (share of images):", "", failure_table(s, s["rows"]), ""]
        for r in (r for r in s["rows"] if r.startswith("curiosa")):
            fm = failure_modes(s, r)
            ex = "; ".join(
                f"{m}: {', '.join(v['examples'])}" for m, v in fm.items() if v["examples"]
            )
            if ex:
                md += [f"- worst {r} images by mode: {ex}"]
        md.append("")
        if s["notes"]:
            md += [f"- note: {n}" for n in s["notes"]] + [""]
        if s["errors"]:
            md += [f"- {len(s['errors'])} error(s), e.g. {s['errors'][0]}", ""]
        md += [
            f"Curves: `evaluate-{s['dataset']}/pr_curves.png`; best and worst images: "
            f"`evaluate-{s['dataset']}/gallery/index.html`.",
            "",
        ]
    md += ["## Columns", "", COLUMN_LEGEND, "", FAILURE_LEGEND, ""]
    if summaries:
        md += [f"- {r}: {summaries[0]['methods'][r]['description']}" for r in summaries[0]["rows"]]
    md_path = results / "saliency.md"
    md_path.write_text("\n".join(md) + "\n")
    slim = []
    for s in summaries:
        d = {k: v for k, v in s.items() if k != "images"}
        d["methods"] = {
            r: {
                k: (v if k != "map" else {kk: vv for kk, vv in v.items() if kk != "pr_curve"})
                for k, v in m.items()
            }
            for r, m in s["methods"].items()
        }
        slim.append(d)
    json_path = results / "saliency.json"
    json_path.write_text(
        json.dumps(
            {
                "command": BENCH_COMMAND,
                "update_command": UPDATE_COMMAND,
                "thesis_msra_b": [
                    dict(zip(("label", "precision", "recall", "f"), t, strict=True))
                    for t in THESIS_ROWS
                ],
                "datasets": slim,
            },
            indent=1,
        )
    )
    return md_path, json_path


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    app.command("evaluate")(evaluate_command)
    bench_app.command("saliency")(bench_saliency_command)
