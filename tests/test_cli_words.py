"""``curiosa learn-words`` refuses a bad memory before it starts learning."""

from __future__ import annotations

import subprocess
import sys


def test_learn_words_refuses_foreign_memory_first(tmp_path):
    foreign = tmp_path / "notes.txt"
    foreign.write_text("not a curiosa memory\n" * 50)
    before = foreign.read_bytes()
    proc = subprocess.run(
        [sys.executable, "-m", "curiosa", "learn-words", "--memory", str(foreign), "--quick",
         "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "notes.txt" in proc.stderr and "Traceback" not in proc.stderr
    # Refused before any learning: no features were computed, nothing written.
    assert "features of" not in proc.stdout
    assert not (tmp_path / "out").exists()
    assert foreign.read_bytes() == before
