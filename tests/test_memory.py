"""Long-term memory: transactions per step, crash safety (real SIGKILL), reopening,
schema version, foreign and corrupt files left untouched."""

from __future__ import annotations

import hashlib
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from objects_support import OBJ_IDS, STREAM, fragment

from curiosa.errors import CuriosaError
from curiosa.grouping import FragmentGrouper
from curiosa.memory import SCHEMA_VERSION, Memory, MemoryFileError

TESTS = Path(__file__).parent


def _fill(mem: Memory, angles=STREAM) -> None:
    for a in angles:
        with mem.step(info={"angle": a}):
            mem.add_fragments([fragment(o, a) for o in OBJ_IDS], f"view{a}", source="test")


def test_store_and_reopen_continues(tmp_path):
    path = tmp_path / "robot.mem"
    with Memory(path) as mem:
        assert mem.created and mem.schema_version == SCHEMA_VERSION
        _fill(mem, STREAM[:3])
        before = sorted((g.id, len(g)) for g in mem.grouper.groups_)
        assert before == [(0, 3), (1, 3), (2, 3)]
        rows = mem.fragment_rows()
        assert len(rows) == 9 and all(len(r["sha256"]) == 64 for r in rows)
        crop, mask = mem.fragment_images(0)[0]
        assert crop.ndim == 3 and mask.dtype == bool and crop.shape[:2] == mask.shape
        assert hashlib.sha256(
            mem._con.execute("SELECT png FROM fragments WHERE id=1").fetchone()[0]
        ).hexdigest() == rows[0]["sha256"]
    with Memory(path) as mem:
        assert not mem.created and mem.n_steps == 3
        assert sorted((g.id, len(g)) for g in mem.grouper.groups_) == before
        assert mem.has_image("view0") and not mem.has_image("view30")
        # the restored summaries equal those of a grouper fed the same stream
        ref = FragmentGrouper()
        for a in STREAM[:3]:
            ref.partial_fit([fragment(o, a) for o in OBJ_IDS], f"view{a}")
        for g, r in zip(mem.grouper.groups_, ref.groups_, strict=True):
            assert g.area == r.area and abs(g.uniformity - r.uniformity) < 1e-9
        _fill(mem, STREAM[3:])  # continues into the same groups
        assert sorted(len(g) for g in mem.grouper.groups_) == [5, 5, 5]
        with pytest.raises(ValueError, match="already"):
            with mem.step():
                mem.add_fragments([fragment(1, 0)], "view0")


def test_failed_step_rolls_back_everything(tmp_path):
    with Memory(tmp_path / "m.mem") as mem:
        _fill(mem, STREAM[:2])
        with pytest.raises(RuntimeError):
            with mem.step():
                mem.add_fragments([fragment(o, 20) for o in OBJ_IDS], "view20")
                mem.put_artifact("learner", b"half-done")
                raise RuntimeError("power cut")
        assert mem.n_steps == 2 and len(mem.fragment_rows()) == 6
        assert mem.get_artifact("learner") is None and not mem.has_image("view20")
        assert sorted(len(g) for g in mem.grouper.groups_) == [2, 2, 2]  # reloaded


def test_artifacts_words_beliefs_observations_detectors(tmp_path):
    path = tmp_path / "m.mem"
    with Memory(path) as mem, mem.step():
        mem.add_fragments([fragment(1, 0)], "view0")
        mem.put_artifact("word-learner", b"\x00\x01blob", {"version": 2})
        mem.add_belief("red", b"belief-1", {"fitness": 0.9})
        mem.add_observation("utterance", {"text": "this is red"}, image_id="f1")
        mem.put_detector(0, "keypoints-sift", b"model", 5, {"templates": 3})
        mem.put_detector(0, "keypoints-sift", b"model2", 8)
    with Memory(path) as mem:
        assert mem.get_artifact("word-learner") == b"\x00\x01blob"
        assert mem.artifact_meta("word-learner") == {"version": 2}
        assert mem.get_artifact("missing") is None
        assert mem.words() == ["red"] and mem.beliefs("red") == [b"belief-1"]
        assert mem.observations("utterance")[0]["data"] == {"text": "this is red"}
        (d,) = mem.detectors()
        assert d["data"] == b"model2" and d["n_members"] == 8
        with pytest.raises(TypeError):
            mem.put_artifact("x", "not bytes")  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="no group"):
            mem.put_detector(99, "keypoints-sift", b"m", 1)


CHILD = textwrap.dedent(
    """
    import sys, time
    sys.path.insert(0, {tests!r})
    from objects_support import fragment
    from curiosa.memory import Memory
    mem = Memory({path!r})
    k = mem.n_steps
    while True:
        with mem.step():
            mem.add_fragments([fragment(1, 0), fragment(16, 0)], f"img{{k}}")
            print("inside", k, flush=True)
            time.sleep(0.03)
            mem.put_artifact(f"a{{k}}", b"x" * 1000)
        print("committed", k, flush=True)
        k += 1
    """
)


def test_sigkill_mid_step_loses_at_most_that_step(tmp_path):
    path = tmp_path / "crash.mem"
    code = CHILD.format(tests=str(TESTS), path=str(path))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    committed = -1
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            line = proc.stdout.readline()
            assert line, "child died"
            what, k = line.split()
            if what == "committed":
                committed = int(k)
            elif committed >= 4:  # inside step committed + 1: kill it mid-transaction
                os.kill(proc.pid, signal.SIGKILL)
                break
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    with Memory(path) as mem:
        assert mem.integrity_check() == "ok"
        n = committed + 1
        assert mem.n_steps == n
        assert len(mem.fragment_rows()) == 2 * n
        assert mem.get_artifact(f"a{committed}") is not None
        assert mem.get_artifact(f"a{n}") is None and not mem.has_image(f"img{n}")
        assert sum(len(g) for g in mem.grouper.groups_) == 2 * n
        with mem.step():  # and it goes on
            mem.add_fragments([fragment(1, 0)], f"img{n}")
        assert mem.n_steps == n + 1


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_foreign_and_corrupt_files_are_refused_and_untouched(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_bytes(b"my precious notes\n" * 100)
    foreign = tmp_path / "other.sqlite"
    con = sqlite3.connect(foreign)
    con.execute("CREATE TABLE t (x)")
    con.execute("INSERT INTO t VALUES (42)")
    con.commit()
    con.close()
    ours = tmp_path / "ours.mem"
    with Memory(ours) as mem:
        _fill(mem, STREAM[:1])
    damaged = tmp_path / "damaged.mem"
    data = bytearray(ours.read_bytes())
    data[100:4096] = b"\xff" * (4096 - 100)  # header kept, schema page destroyed
    damaged.write_bytes(bytes(data))
    for f, msg in ((text, "not an SQLite"), (foreign, "not a curiosa memory"),
                   (damaged, "damaged")):
        before = _digest(f)
        with pytest.raises(MemoryFileError, match=msg) as info:
            Memory(f)
        assert isinstance(info.value, CuriosaError)
        assert str(f) in str(info.value)
        assert _digest(f) == before
        assert not Path(str(f) + "-wal").exists()


def test_newer_schema_and_other_thresholds_refused(tmp_path):
    path = tmp_path / "m.mem"
    Memory(path, grouper=FragmentGrouper(t_chroma=0.3)).close()
    with pytest.raises(MemoryFileError, match="grouper"):
        Memory(path, grouper=FragmentGrouper(t_chroma=0.5))
    with Memory(path) as mem:
        assert mem.grouper.t_chroma == 0.3
    # new_grouper is for a new memory only: this one keeps its own thresholds
    with Memory(path, new_grouper=FragmentGrouper(t_chroma=0.5)) as mem:
        assert mem.grouper.t_chroma == 0.3
    with Memory(tmp_path / "new.mem", new_grouper=FragmentGrouper(t_chroma=0.5)) as mem:
        assert mem.grouper.t_chroma == 0.5
    con = sqlite3.connect(path)
    con.execute(f"PRAGMA user_version={SCHEMA_VERSION + 1}")
    con.close()
    before = _digest(path)
    with pytest.raises(MemoryFileError, match="newer"):
        Memory(path)
    assert _digest(path) == before


def test_new_memory_in_a_new_folder(tmp_path):
    path = tmp_path / "not" / "yet" / "robot.mem"
    with Memory(path) as mem:
        assert mem.created
    assert path.is_file()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(MemoryFileError, match="cannot create its folder"):
        Memory(blocker / "robot.mem")


SCHEMA_1 = TESTS / "fixtures" / "memory" / "schema1.mem"


def _npz_descriptors(path: Path) -> dict:
    import io

    import numpy as np

    con = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    try:
        rows = con.execute("SELECT id, descriptor FROM fragments ORDER BY id").fetchall()
    finally:
        con.close()
    return {fid: dict(np.load(io.BytesIO(b))) for fid, b in rows}


def test_a_schema_1_memory_is_migrated_and_continues(tmp_path):
    import shutil

    import numpy as np

    from curiosa.learning import ObjectLearner

    path = tmp_path / "old.mem"
    shutil.copy(SCHEMA_1, path)
    stored = _npz_descriptors(path)  # as curiosa of session 24 wrote them
    assert len(stored) == 6
    with Memory(path) as mem:
        assert mem.schema_version == SCHEMA_VERSION == 2
        members = {m.key: m.descriptor for g in mem.grouper.groups_ for m in g.members}
        assert set(members) == set(stored)
        for fid, d in members.items():
            a = d.to_arrays()
            for k in ("shape", "chroma", "lhist"):
                assert np.array_equal(a[k], stored[fid][k])
        # what it learned is there: a detector, and the learning goes on from it
        learner = ObjectLearner(mem, min_members=3)
        assert len(learner.detector) == 1
        n = len(mem.grouper)
        frame = np.full((240, 320, 3), 140, np.uint8)
        frame[100:140, 100:150] = (200, 30, 30)
        res = learner.step(frame, "new frame")
        assert res.n_fragments >= 1 and len(mem.grouper) > n
    with Memory(path) as mem:  # reopened at version 2, nothing to migrate
        assert mem.schema_version == 2 and mem.has_image("new frame")
        assert {m.key for g in mem.grouper.groups_ for m in g.members} >= set(stored)


def test_damaged_descriptors_are_named_and_the_file_is_left_alone(tmp_path):
    import shutil

    path = tmp_path / "old.mem"
    shutil.copy(SCHEMA_1, path)
    con = sqlite3.connect(path)
    (fid,) = con.execute("SELECT MIN(id) FROM fragments").fetchone()
    con.execute("UPDATE fragments SET descriptor=? WHERE id=?", (b"PK\x03\x04 garbage", fid))
    con.commit()
    con.close()
    before = _digest(path)
    with pytest.raises(MemoryFileError, match=f"schema version 1 to 2.*fragment {fid}"):
        Memory(path)
    assert _digest(path) == before  # the migration was rolled back
    # a version-2 file with a damaged descriptor
    new = tmp_path / "new.mem"
    with Memory(new) as mem:
        _fill(mem, STREAM[:2])
    con = sqlite3.connect(new)
    (fid,) = con.execute("SELECT MAX(id) FROM fragments").fetchone()
    con.execute("UPDATE fragments SET descriptor=substr(descriptor, 1, 30) WHERE id=?",
                (fid,))
    con.commit()
    con.close()
    before = _digest(new)
    with pytest.raises(MemoryFileError, match=f"descriptor of fragment {fid} is damaged"):
        Memory(new)
    assert _digest(new) == before
