"""Writing extraction results to a folder: per image the saliency map, the segmentation,
the overlay, the fragments as PNG cut-outs and a JSON; and an HTML page showing them."""

from __future__ import annotations

import html
import json
from dataclasses import dataclass
from pathlib import Path

from .extraction import Extraction
from .visualize import labels_to_rgb, overlay_fragments, saliency_to_rgb, save_png


@dataclass
class ImageRecord:
    """What was written for one image, for the HTML index."""

    source: str
    stem: str
    n_fragments: int
    n_segments: int
    p: float
    ms: float


def write_extraction(
    out_dir: Path, stem: str, source: str, ex: Extraction, ms: float
) -> ImageRecord:
    """Write the files of one image's extraction under ``out_dir``; return its record."""
    out_dir.mkdir(parents=True, exist_ok=True)
    image = ex.fragments[0].image if ex.fragments else None
    save_png(out_dir / f"{stem}_saliency.png", saliency_to_rgb(ex.saliency))
    save_png(out_dir / f"{stem}_segments.png", labels_to_rgb(ex.labels))
    frag_files = []
    if image is not None:
        save_png(out_dir / f"{stem}_overlay.png", overlay_fragments(image, ex.fragments))
        for i, f in enumerate(ex.fragments, start=1):
            name = f"{stem}_fragment{i:02d}.png"
            save_png(out_dir / name, f.crop())
            frag_files.append(name)
    info = {
        "source": source,
        "shape": list(ex.saliency.shape),
        "p": round(float(ex.p), 4),
        "segments": int(ex.labels.max()) + 1,
        "ms": round(ms, 2),
        "fragments": [
            dict(f.to_dict(), id=i, file=frag_files[i - 1])
            for i, f in enumerate(ex.fragments, start=1)
        ],
    }
    (out_dir / f"{stem}.json").write_text(json.dumps(info, indent=2))
    return ImageRecord(source, stem, len(ex.fragments), info["segments"], float(ex.p), ms)


def write_overlay_for_empty(out_dir: Path, stem: str, image) -> None:
    """An image with no fragment still gets an overlay (the plain image) for the page."""
    save_png(out_dir / f"{stem}_overlay.png", image)


def write_index(
    out_dir: Path, records: list[ImageRecord], title: str = "curiosa extraction"
) -> Path:
    """An HTML page with, per image, overlay, saliency map, segmentation and fragments."""
    rows = []
    for r in records:
        info = json.loads((out_dir / f"{r.stem}.json").read_text())
        frags = (
            "".join(
                f'<img class="frag" src="{html.escape(f["file"])}" title="#{f["id"]}: '
                f'area {f["area"]}, saliency {f["mean_saliency"]}">'
                for f in info["fragments"]
            )
            or "<em>no salient object</em>"
        )
        rows.append(
            f"<tr><td><b>{html.escape(Path(r.source).name)}</b><br>{r.n_fragments} object(s)"
            f"<br>{r.n_segments} segments<br>p = {r.p:.2f}<br>{r.ms:.1f} ms</td>"
            f'<td><img src="{r.stem}_overlay.png"></td>'
            f'<td><img src="{r.stem}_saliency.png"></td>'
            f'<td><img src="{r.stem}_segments.png"></td><td>{frags}</td></tr>'
        )
    page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; }}
table {{ border-collapse: collapse; }}
td, th {{ border-bottom: 1px solid #ccc; padding: 6px; vertical-align: top; }}
td img {{ max-width: 260px; max-height: 200px; }}
img.frag {{ max-width: 110px; max-height: 110px; margin: 2px; border: 1px solid #999;
  background: #000; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
<p>{len(records)} image(s), {sum(r.n_fragments for r in records)} salient object(s).
Columns: objects outlined and numbered, saliency map (Eq. 6), segmentation
(Algorithm 3, false colour), the fragments cut out.</p>
<table><tr><th>image</th><th>objects</th><th>saliency</th><th>segments</th>
<th>fragments</th></tr>
{"".join(rows)}
</table></body></html>
"""
    path = out_dir / "index.html"
    path.write_text(page)
    return path
