"""The ``curiosa extract`` command, run as a user would (a real subprocess)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
from PIL import Image


def run(*args, check=True):
    proc = subprocess.run(
        [sys.executable, "-m", "curiosa", *args], capture_output=True, text=True, timeout=300
    )
    if check and proc.returncode != 0:
        raise AssertionError(proc.stdout + proc.stderr)
    return proc


def test_help_everywhere():
    assert "extract" in run("--help").stdout
    out = run("extract", "--help").stdout
    assert "--out" in out and "--p" in out


def test_extract_folder_writes_everything(tmp_path, fixtures_dir):
    out = tmp_path / "out"
    proc = run("extract", str(fixtures_dir / "images"), "--out", str(out), "--p", "0.4")
    names = sorted(p.stem for p in (fixtures_dir / "images").iterdir())
    for stem in names:
        for suffix in ("_saliency.png", "_segments.png", "_overlay.png", ".json"):
            assert (out / f"{stem}{suffix}").stat().st_size > 0
        info = json.loads((out / f"{stem}.json").read_text())
        assert info["p"] == 0.4 and info["segments"] >= 1
        for frag in info["fragments"]:
            assert (out / frag["file"]).exists()
            x, y, w, h = frag["bbox"]
            assert w > 0 and h > 0 and frag["area"] <= w * h
    page = (out / "index.html").read_text()
    assert all(f"{s}_overlay.png" in page for s in names)
    assert f"{len(names)} image(s)" in proc.stdout


def test_extract_bad_inputs(tmp_path):
    proc = run("extract", str(tmp_path / "missing.png"), "--out", str(tmp_path), check=False)
    assert proc.returncode == 2 and "missing.png: no such file" in proc.stderr
    assert "Traceback" not in proc.stderr
    (tmp_path / "bad.png").write_bytes(b"not a png")
    good = np.full((60, 80, 3), 100, np.uint8)
    good[20:40, 30:50] = (240, 10, 10)
    Image.fromarray(good).save(tmp_path / "good.png")
    proc = run(
        "extract",
        str(tmp_path / "bad.png"),
        str(tmp_path / "good.png"),
        "--out",
        str(tmp_path / "o"),
    )
    assert "skipped" in proc.stderr and "bad.png" in proc.stderr
    assert (tmp_path / "o" / "good.json").exists()
    proc = run(
        "extract", str(tmp_path / "good.png"), "--p", "3", "--out", str(tmp_path / "o"), check=False
    )
    assert proc.returncode == 2 and "p must be" in proc.stderr and "Traceback" not in proc.stderr


def test_usage_errors_are_one_clear_line():
    # An unknown command and a bad option value are the user's mistakes: typer's usage
    # message, exit code 2, never a traceback.
    proc = run("no-such-command", check=False)
    assert proc.returncode == 2 and "No such command" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = run("extract", "x.png", "--p", "not-a-number", check=False)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
