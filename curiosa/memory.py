"""Long-term memory in SQLite (spec §10: "everything learned persists across runs").

One file holds what the robot has learned: the fragments it cut out (PNG bytes and their
sha256), the groups they form, the detectors trained from the groups, and tables for the
word-learning level (words, beliefs, observations) plus a generic ``artifacts`` table
(named blobs with JSON metadata) for anything else, e.g. a whole serialised learner.

Guarantees
----------
* **One transaction per learning step.** Everything written inside ``with memory.step():``
  is committed together at the end of the block, or not at all (an exception rolls the
  step back and the in-memory grouper is reloaded from the file so both agree).
* **Crash safety.** The database runs in WAL mode with ``synchronous=NORMAL``: a process
  killed at any moment (SIGKILL included) loses at most the step in progress; committed
  steps survive. (On power loss the last few committed steps may also be lost, never the
  file's consistency; use ``synchronous="FULL"`` to trade speed for that.)
* **Continuation.** Reopening a memory restores the grouper (thresholds and every
  group's members and running summary) from the stored fragment descriptors, so
  ``partial_fit`` continues exactly where the previous run stopped; image ids already
  seen are known (:meth:`Memory.has_image`).
* **Versioned schema.** ``PRAGMA user_version`` is the schema version; ``MIGRATIONS[k]``
  brings version ``k`` to ``k + 1``; a file from a newer curiosa is refused. A marker row
  ``meta('format') = 'curiosa-memory'`` identifies our files.
* **Never overwrite what is not ours.** A file that is not SQLite, or an SQLite database
  without our marker, or a damaged one, raises :class:`MemoryFileError` before anything
  is written to it.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import sqlite3
import struct
import time
import zlib
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

from .errors import CuriosaError
from .grouping import Descriptor, FragmentGrouper, Member

__all__ = ["MIGRATIONS", "SCHEMA_VERSION", "Memory", "MemoryFileError", "open_memory"]

FORMAT_MARKER = "curiosa-memory"
_SQLITE_MAGIC = b"SQLite format 3\x00"


class MemoryFileError(CuriosaError, OSError):
    """A memory file that curiosa cannot use: not SQLite, not a curiosa memory, damaged,
    or written by a newer version. The file is left untouched."""


_V1 = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE steps (
    id INTEGER PRIMARY KEY, started REAL NOT NULL, finished REAL, info TEXT
);
CREATE TABLE images (
    id TEXT PRIMARY KEY, source TEXT, step INTEGER REFERENCES steps(id), width INTEGER,
    height INTEGER, n_fragments INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE groups (
    id INTEGER PRIMARY KEY, created_step INTEGER REFERENCES steps(id), label TEXT,
    n_members INTEGER NOT NULL DEFAULT 0, info TEXT
);
CREATE TABLE fragments (
    id INTEGER PRIMARY KEY, image_id TEXT NOT NULL, group_id INTEGER REFERENCES groups(id),
    step INTEGER REFERENCES steps(id), x INTEGER, y INTEGER, w INTEGER, h INTEGER,
    area INTEGER, png BLOB NOT NULL, mask_png BLOB NOT NULL, sha256 TEXT NOT NULL,
    descriptor BLOB NOT NULL
);
CREATE INDEX fragments_group ON fragments(group_id);
CREATE INDEX fragments_sha ON fragments(sha256);
CREATE TABLE detectors (
    id INTEGER PRIMARY KEY, group_id INTEGER REFERENCES groups(id), kind TEXT NOT NULL,
    data BLOB NOT NULL, n_members INTEGER, step INTEGER REFERENCES steps(id), meta TEXT,
    UNIQUE (group_id, kind)
);
CREATE TABLE artifacts (
    name TEXT PRIMARY KEY, data BLOB NOT NULL, meta TEXT, step INTEGER, updated REAL
);
CREATE TABLE words (
    id INTEGER PRIMARY KEY, word TEXT UNIQUE NOT NULL, meta TEXT, step INTEGER
);
CREATE TABLE beliefs (
    id INTEGER PRIMARY KEY, word_id INTEGER REFERENCES words(id), data BLOB, meta TEXT,
    step INTEGER
);
CREATE TABLE observations (
    id INTEGER PRIMARY KEY, step INTEGER REFERENCES steps(id), kind TEXT NOT NULL,
    image_id TEXT, data TEXT
);
"""


def _migrate_0_to_1(con: sqlite3.Connection) -> None:
    for stmt in _V1.split(";"):
        if stmt.strip():
            con.execute(stmt)
    con.execute("INSERT INTO meta VALUES ('format', ?)", (FORMAT_MARKER,))
    con.execute("INSERT INTO meta VALUES ('created', ?)", (str(time.time()),))


def _unpack_npz_descriptor(b: bytes) -> Descriptor:
    """A descriptor as schema version 1 stored it (``numpy.savez_compressed``)."""
    z = np.load(io.BytesIO(b), allow_pickle=False)
    return Descriptor.from_arrays({k: z[k] for k in z.files})


def _migrate_1_to_2(con: sqlite3.Connection) -> None:
    # descriptors: from .npz archives to the packed form of _pack_descriptor (session 25:
    # the archives took 0.5 ms to write and 0.4 ms to read per fragment)
    packed = []
    for fid, b in con.execute("SELECT id, descriptor FROM fragments"):
        try:
            packed.append((_pack_descriptor(_unpack_npz_descriptor(b)), fid))
        except Exception as exc:  # whatever numpy's reader raises on damaged bytes
            raise ValueError(f"the descriptor of fragment {fid} is damaged ({exc})") from None
    con.executemany("UPDATE fragments SET descriptor=? WHERE id=?", packed)


#: ``MIGRATIONS[k]`` takes a memory from schema version ``k`` to ``k + 1`` (run inside one
#: transaction each). Append to this list to change the schema; never edit an entry.
MIGRATIONS = [_migrate_0_to_1, _migrate_1_to_2]
SCHEMA_VERSION = len(MIGRATIONS)


def _png(arr: np.ndarray) -> bytes:
    a = arr if arr.ndim == 2 else cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", a)
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def _unpng(data: bytes, color: bool = True) -> np.ndarray:
    flag = cv2.IMREAD_COLOR if color else cv2.IMREAD_GRAYSCALE
    a = cv2.imdecode(np.frombuffer(data, np.uint8), flag)
    return cv2.cvtColor(a, cv2.COLOR_BGR2RGB) if color else a


#: A stored descriptor (schema version 2): this header (a tag; area, width and height;
#: the chromaticity histogram's bins per side and the luminance histogram's bins), then
#: both histograms as little-endian float32, zlib-compressed.
_DESCRIPTOR_HEAD = struct.Struct("<4s3d2H")
_DESCRIPTOR_TAG = b"DSC2"


def _pack_descriptor(d: Descriptor) -> bytes:
    chroma = np.ascontiguousarray(d.chroma, "<f4")
    lhist = np.ascontiguousarray(d.lhist, "<f4")
    head = _DESCRIPTOR_HEAD.pack(_DESCRIPTOR_TAG, float(d.area), float(d.width),
                                 float(d.height), chroma.shape[0], lhist.shape[0])
    return head + zlib.compress(chroma.tobytes() + lhist.tobytes(), 1)


def _unpack_descriptor(b: bytes) -> Descriptor:
    """Inverse of :func:`_pack_descriptor`; ValueError on damaged bytes."""
    try:
        tag, area, width, height, bins, lbins = _DESCRIPTOR_HEAD.unpack_from(b)
        v = np.frombuffer(zlib.decompress(b[_DESCRIPTOR_HEAD.size :]), "<f4")
    except (struct.error, zlib.error, TypeError, ValueError) as exc:
        raise ValueError(f"damaged ({exc})") from None
    if tag != _DESCRIPTOR_TAG or len(v) != bins * bins + lbins:
        raise ValueError("damaged (not a descriptor of this schema)")
    return Descriptor(area, int(width), int(height),
                      v[: bins * bins].reshape(bins, bins).astype(np.float32),
                      v[bins * bins :].astype(np.float32))


def _read_marker(path: Path, immutable: bool) -> tuple[str | None, int]:
    uri = f"{path.resolve().as_uri()}?mode=ro" + ("&immutable=1" if immutable else "")
    con = sqlite3.connect(uri, uri=True)
    try:
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master")}
        marker = None
        if "meta" in tables:
            row = con.execute("SELECT value FROM meta WHERE key='format'").fetchone()
            marker = row[0] if row else None
        version = int(con.execute("PRAGMA user_version").fetchone()[0])
    finally:
        con.close()
    return marker, version


def _check_file(path: Path) -> bool:
    """True when ``path`` is a new memory (absent or empty); raise if it is not ours."""
    if not path.exists():
        return True
    if path.is_dir():
        raise MemoryFileError(f"{path}: is a folder, not a memory file")
    size = path.stat().st_size
    if size == 0:
        return True
    with path.open("rb") as fh:
        head = fh.read(16)
    if head != _SQLITE_MAGIC:
        raise MemoryFileError(
            f"{path}: not a curiosa memory (not an SQLite database); refusing to touch it"
        )
    try:
        # immutable: no lock, no -wal/-shm files created next to someone else's file
        # ... unless a write-ahead log exists already (ours after a crash, or open in
        # another process): then read through it, which creates nothing new
        has_wal = Path(str(path) + "-wal").exists()
        marker, version = _read_marker(path, immutable=not has_wal)
    except sqlite3.DatabaseError as exc:
        raise MemoryFileError(
            f"{path}: damaged SQLite file ({exc}); refusing to touch it"
        ) from None
    if marker != FORMAT_MARKER:
        raise MemoryFileError(
            f"{path}: an SQLite database but not a curiosa memory (no '{FORMAT_MARKER}' "
            "marker); refusing to touch it"
        )
    if version > SCHEMA_VERSION:
        raise MemoryFileError(
            f"{path}: memory schema version {version} is newer than this curiosa knows "
            f"({SCHEMA_VERSION}); upgrade curiosa"
        )
    return False


class Memory:
    """The long-term memory: an SQLite file plus the grouper rebuilt from it.

    Parameters
    ----------
    path : path-like
        The memory file; created when absent (or empty).
    grouper : FragmentGrouper, optional
        Thresholds for a *new* memory (stored in the file). A reopened memory uses its
        stored thresholds; passing a grouper with different ones is an error.
    new_grouper : FragmentGrouper, optional
        Thresholds for a new memory only, when ``grouper`` is not given: a reopened
        memory keeps its own without complaint (what ``learn-objects`` passes: the
        configuration's grouper, :func:`curiosa.grouping.grouper_for`). Without either,
        a new memory gets :class:`FragmentGrouper`'s defaults.
    synchronous : {"NORMAL", "FULL"}
        SQLite durability (see the module docs).

    Examples
    --------
    >>> with Memory("robot.mem") as mem:                              # doctest: +SKIP
    ...     with mem.step(info={"frame": 0}):
    ...         ids = mem.add_fragments(fragments, image_id="frame0")
    """

    def __init__(self, path: str | os.PathLike, grouper: FragmentGrouper | None = None,
                 synchronous: str = "NORMAL",
                 new_grouper: FragmentGrouper | None = None) -> None:
        self.path = Path(path)
        if synchronous not in ("NORMAL", "FULL"):
            raise ValueError(f"synchronous must be 'NORMAL' or 'FULL', got {synchronous!r}")
        new = _check_file(self.path)
        if new:
            # A new memory may be asked for in a folder that does not exist yet.
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise MemoryFileError(f"{self.path}: cannot create its folder ({exc})") from None
        try:
            self._con = sqlite3.connect(str(self.path), isolation_level=None,
                                        check_same_thread=False)
        except sqlite3.Error as exc:
            raise MemoryFileError(f"{self.path}: cannot open ({exc})") from None
        try:
            self._setup(grouper, synchronous, new_grouper)
        except BaseException:
            self._con.close()
            self._con = None
            raise
        self.created = new

    def _setup(self, grouper: FragmentGrouper | None, synchronous: str,
               new_grouper: FragmentGrouper | None) -> None:
        self._con.execute("PRAGMA journal_mode=WAL")
        self._con.execute(f"PRAGMA synchronous={synchronous}")
        self._con.execute("PRAGMA foreign_keys=ON")
        self._step: int | None = None
        self._migrate()
        stored = self.get_meta("grouper")
        wanted = None
        if grouper is not None:
            wanted = {k: v for k, v in grouper.get_params().items() if k != "keep_pixels"}
        if stored is None:
            if wanted is None:  # (a grouper without groups is falsy: it has a len)
                first = FragmentGrouper() if new_grouper is None else new_grouper
                wanted = {k: v for k, v in first.get_params().items() if k != "keep_pixels"}
            with self._tx():
                self._set_meta("grouper", json.dumps(wanted))
        else:
            params = json.loads(stored)
            if wanted is not None and wanted != params:
                raise MemoryFileError(
                    f"{self.path}: this memory was made with grouper {params}; "
                    f"cannot continue it with {wanted}"
                )
        self._grouper_params = json.loads(self.get_meta("grouper"))
        self.grouper = self._load_grouper()

    # -- plumbing ---------------------------------------------------------------------
    @contextlib.contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        if self._con.in_transaction:
            yield self._con
            return
        self._con.execute("BEGIN IMMEDIATE")
        try:
            yield self._con
        except BaseException:
            self._con.execute("ROLLBACK")
            raise
        self._con.execute("COMMIT")

    def _migrate(self) -> None:
        version = self._con.execute("PRAGMA user_version").fetchone()[0]
        while version < SCHEMA_VERSION:
            try:
                with self._tx() as con:
                    MIGRATIONS[version](con)
                    con.execute(f"PRAGMA user_version={version + 1}")
            except (ValueError, sqlite3.Error) as exc:  # rolled back: the file stays as it was
                raise MemoryFileError(
                    f"{self.path}: cannot bring schema version {version} to {version + 1}: "
                    f"{exc}") from None
            version += 1

    @property
    def schema_version(self) -> int:
        """``PRAGMA user_version`` of the file."""
        return int(self._con.execute("PRAGMA user_version").fetchone()[0])

    def get_meta(self, key: str) -> str | None:
        """A value of the ``meta`` table."""
        row = self._con.execute("SELECT value FROM meta WHERE key=?", (key,)).fetchone()
        return row[0] if row else None

    def _set_meta(self, key: str, value: str) -> None:
        self._con.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))

    def set_meta(self, key: str, value: str) -> None:
        """Set a value of the ``meta`` table (inside the current step, if any)."""
        with self._tx():
            self._set_meta(key, value)

    def close(self) -> None:
        """Close the file (a step in progress is rolled back)."""
        if self._con is not None:
            if self._con.in_transaction:
                self._con.execute("ROLLBACK")
            self._con.close()
            self._con = None

    def __enter__(self) -> Memory:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- steps --------------------------------------------------------------------------
    @contextlib.contextmanager
    def step(self, info: dict | None = None) -> Iterator[int]:
        """One learning step: a transaction holding everything written inside the block.

        Yields the step number. On an exception the step is rolled back and the grouper
        is reloaded from the file, so memory and file stay in agreement.
        """
        if self._step is not None:
            raise RuntimeError("steps do not nest")
        self._con.execute("BEGIN IMMEDIATE")
        try:
            cur = self._con.execute(
                "INSERT INTO steps (started, info) VALUES (?, ?)",
                (time.time(), json.dumps(info) if info else None),
            )
            self._step = int(cur.lastrowid)
            yield self._step
            self._con.execute("UPDATE steps SET finished=? WHERE id=?", (time.time(), self._step))
            self._con.execute("COMMIT")
        except BaseException:
            if self._con is not None and self._con.in_transaction:
                self._con.execute("ROLLBACK")
                self.grouper = self._load_grouper()
            raise
        finally:
            self._step = None

    @property
    def n_steps(self) -> int:
        """Committed learning steps."""
        return int(self._con.execute("SELECT COUNT(*) FROM steps").fetchone()[0])

    # -- fragments and groups ---------------------------------------------------------
    def has_image(self, image_id: str) -> bool:
        """Whether an image with this id was already learned from."""
        row = self._con.execute("SELECT 1 FROM images WHERE id=?", (str(image_id),)).fetchone()
        return row is not None

    def add_fragments(self, fragments: Sequence, image_id: str, source: str | None = None,
                      shape: tuple[int, int] | None = None) -> list[int]:
        """Group the fragments of one image (Algorithm 1) and store them.

        Parameters
        ----------
        fragments : list of Fragment
            The salient objects of one image (may be empty: the image is still recorded).
        image_id : str
            Unique id of the image (e.g. file name, or video name and frame number).
        source : str, optional
            Where the image came from.
        shape : (h, w), optional
            Image size (taken from the fragments when omitted).

        Returns
        -------
        list of int
            Group id of each fragment.
        """
        image_id = str(image_id)
        with self._tx() as con:
            if self.has_image(image_id):
                raise ValueError(f"image {image_id!r} is already in the memory")
            if shape is None and fragments:
                shape = fragments[0].mask.shape
            con.execute(
                "INSERT INTO images (id, source, step, width, height, n_fragments) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                (image_id, source, self._step, None if shape is None else int(shape[1]),
                 None if shape is None else int(shape[0]), len(fragments)),
            )
            n_before = len(self.grouper.groups_)
            try:
                gids = self.grouper.partial_fit(fragments, image_id)
            except BaseException:
                self.grouper = self._load_grouper()
                raise
            for gid in (g.id for g in self.grouper.groups_[n_before:]):  # new groups come last
                con.execute("INSERT INTO groups (id, created_step) VALUES (?, ?)",
                            (gid, self._step))
            for f, gid in zip(fragments, gids, strict=True):
                member = self.grouper.group(gid).members[-1]
                crop = member.crop if member.crop is not None else f.crop(masked=False)
                mask = member.mask if member.mask is not None else f.crop_mask()
                png = _png(crop)
                x, y, w, h = (int(v) for v in f.bbox)
                cur = con.execute(
                    "INSERT INTO fragments (image_id, group_id, step, x, y, w, h, area, png, "
                    "mask_png, sha256, descriptor) VALUES (?,?,?,?,?,?,?,?,?,?,?,?)",
                    (image_id, gid, self._step, x, y, w, h, int(f.area), png,
                     _png(mask.astype(np.uint8) * 255), hashlib.sha256(png).hexdigest(),
                     _pack_descriptor(member.descriptor)),
                )
                member.key = int(cur.lastrowid)
                con.execute("UPDATE groups SET n_members = n_members + 1 WHERE id=?", (gid,))
        return gids

    def _load_grouper(self) -> FragmentGrouper:
        g = FragmentGrouper(**self._grouper_params)
        g.keep_pixels = False  # pixels stay in the file; see fragment_images()
        rows = self._con.execute(
            "SELECT f.id, f.group_id, f.image_id, f.x, f.y, f.w, f.h, f.descriptor "
            "FROM fragments f ORDER BY f.id"
        )
        for fid, gid, image_id, x, y, w, h, desc in rows:
            try:
                d = _unpack_descriptor(desc)
            except ValueError as exc:
                raise MemoryFileError(
                    f"{self.path}: the descriptor of fragment {fid} is {exc}") from None
            g.restore_member(int(gid), Member(d, image_id, bbox=(x, y, w, h), key=int(fid)))
        g.n_images_ = int(self._con.execute("SELECT COUNT(*) FROM images").fetchone()[0])
        # keep group numbering going even past groups whose members were all deleted
        top = self._con.execute("SELECT MAX(id) FROM groups").fetchone()[0]
        if top is not None:
            g._next_id = max(g._next_id, int(top) + 1)
        return g

    def fragment_images(self, group_id: int, limit: int | None = None
                        ) -> list[tuple[np.ndarray, np.ndarray]]:
        """(crop, mask) of the fragments of one group, in arrival order."""
        q = "SELECT png, mask_png FROM fragments WHERE group_id=? ORDER BY id"
        if limit is not None:
            q += f" LIMIT {int(limit)}"
        return [(_unpng(p), _unpng(m, color=False) > 127)
                for p, m in self._con.execute(q, (int(group_id),))]

    def fragment_rows(self, group_id: int | None = None) -> list[dict]:
        """Stored fragment records (no pixels): id, image_id, group_id, bbox, area, sha256."""
        q = "SELECT id, image_id, group_id, x, y, w, h, area, sha256 FROM fragments"
        args: tuple = ()
        if group_id is not None:
            q += " WHERE group_id=?"
            args = (int(group_id),)
        return [
            {"id": r[0], "image_id": r[1], "group_id": r[2], "bbox": (r[3], r[4], r[5], r[6]),
             "area": r[7], "sha256": r[8]}
            for r in self._con.execute(q + " ORDER BY id", args)
        ]

    def groups(self) -> list[dict]:
        """Groups with their member counts and labels, largest first."""
        rows = self._con.execute(
            "SELECT id, n_members, label, created_step FROM groups ORDER BY n_members DESC, id"
        )
        return [{"id": r[0], "n_members": r[1], "label": r[2], "created_step": r[3]}
                for r in rows]

    def set_group_label(self, group_id: int, label: str | None) -> None:
        """Name a group (e.g. the word a tutor said)."""
        with self._tx() as con:
            con.execute("UPDATE groups SET label=? WHERE id=?", (label, int(group_id)))

    # -- detectors ----------------------------------------------------------------------
    def put_detector(self, group_id: int, kind: str, data: bytes, n_members: int,
                     meta: dict | None = None) -> None:
        """Store (or replace) the detector of ``kind`` trained for a group."""
        row = self._con.execute("SELECT 1 FROM groups WHERE id=?", (int(group_id),)).fetchone()
        if row is None:
            raise ValueError(f"no group {group_id} in the memory")
        with self._tx() as con:
            con.execute(
                "INSERT INTO detectors (group_id, kind, data, n_members, step, meta) "
                "VALUES (?,?,?,?,?,?) ON CONFLICT (group_id, kind) DO UPDATE SET "
                "data=excluded.data, n_members=excluded.n_members, step=excluded.step, "
                "meta=excluded.meta",
                (int(group_id), kind, sqlite3.Binary(data), int(n_members), self._step,
                 json.dumps(meta) if meta else None),
            )

    def drop_detector(self, group_id: int, kind: str) -> bool:
        """Remove the detector of ``kind`` stored for a group (inside the current step, if
        any); returns whether there was one."""
        with self._tx() as con:
            cur = con.execute("DELETE FROM detectors WHERE group_id=? AND kind=?",
                              (int(group_id), kind))
        return cur.rowcount > 0

    def detectors(self, kind: str | None = None) -> list[dict]:
        """Stored detectors: group_id, kind, data, n_members, meta."""
        q = "SELECT group_id, kind, data, n_members, meta FROM detectors"
        args: tuple = ()
        if kind is not None:
            q += " WHERE kind=?"
            args = (kind,)
        return [{"group_id": r[0], "kind": r[1], "data": bytes(r[2]), "n_members": r[3],
                 "meta": json.loads(r[4]) if r[4] else None}
                for r in self._con.execute(q + " ORDER BY group_id", args)]

    # -- artifacts, words, beliefs, observations -----------------------------------------
    def put_artifact(self, name: str, data: bytes, meta: dict | None = None) -> None:
        """Store (or replace) a named blob, e.g. a serialised word learner."""
        if not isinstance(data, bytes | bytearray | memoryview):
            raise TypeError(f"artifact data must be bytes, got {type(data).__name__}")
        with self._tx() as con:
            con.execute(
                "INSERT OR REPLACE INTO artifacts (name, data, meta, step, updated) "
                "VALUES (?,?,?,?,?)",
                (str(name), sqlite3.Binary(bytes(data)), json.dumps(meta) if meta else None,
                 self._step, time.time()),
            )

    def get_artifact(self, name: str) -> bytes | None:
        """The blob stored under ``name``, or None."""
        row = self._con.execute("SELECT data FROM artifacts WHERE name=?", (name,)).fetchone()
        return bytes(row[0]) if row else None

    def artifact_meta(self, name: str) -> dict | None:
        """The metadata stored with an artifact, or None."""
        row = self._con.execute("SELECT meta FROM artifacts WHERE name=?", (name,)).fetchone()
        return json.loads(row[0]) if row and row[0] else None

    def add_word(self, word: str, meta: dict | None = None) -> int:
        """Record a word (idempotent); return its id."""
        with self._tx() as con:
            con.execute("INSERT OR IGNORE INTO words (word, meta, step) VALUES (?,?,?)",
                        (word, json.dumps(meta) if meta else None, self._step))
            return int(con.execute("SELECT id FROM words WHERE word=?", (word,)).fetchone()[0])

    def words(self) -> list[str]:
        """All recorded words, in order of first appearance."""
        return [r[0] for r in self._con.execute("SELECT word FROM words ORDER BY id")]

    def add_belief(self, word: str, data: bytes, meta: dict | None = None) -> int:
        """Store a belief about a word (the word is recorded when new)."""
        wid = self.add_word(word)
        with self._tx() as con:
            cur = con.execute("INSERT INTO beliefs (word_id, data, meta, step) VALUES (?,?,?,?)",
                              (wid, sqlite3.Binary(data), json.dumps(meta) if meta else None,
                               self._step))
            return int(cur.lastrowid)

    def beliefs(self, word: str) -> list[bytes]:
        """Beliefs stored for a word, oldest first."""
        rows = self._con.execute(
            "SELECT b.data FROM beliefs b JOIN words w ON b.word_id = w.id WHERE w.word=? "
            "ORDER BY b.id", (word,))
        return [bytes(r[0]) for r in rows]

    def add_observation(self, kind: str, data: dict, image_id: str | None = None) -> int:
        """Record an observation (a detection, an utterance ...) as JSON."""
        with self._tx() as con:
            cur = con.execute(
                "INSERT INTO observations (step, kind, image_id, data) VALUES (?,?,?,?)",
                (self._step, kind, image_id, json.dumps(data)))
            return int(cur.lastrowid)

    def observations(self, kind: str | None = None) -> list[dict]:
        """Recorded observations (kind, image_id, data, step), oldest first."""
        q = "SELECT kind, image_id, data, step FROM observations"
        args: tuple = ()
        if kind is not None:
            q += " WHERE kind=?"
            args = (kind,)
        return [{"kind": r[0], "image_id": r[1], "data": json.loads(r[2]), "step": r[3]}
                for r in self._con.execute(q + " ORDER BY id", args)]

    def integrity_check(self) -> str:
        """SQLite's ``PRAGMA integrity_check`` ("ok" when sound)."""
        return str(self._con.execute("PRAGMA integrity_check").fetchone()[0])

    def __repr__(self) -> str:
        if self._con is None:
            return f"Memory({str(self.path)!r}, closed)"
        return (f"Memory({str(self.path)!r}: {self.n_steps} step(s), "
                f"{len(self.grouper)} group(s))")


def open_memory(path: str | os.PathLike, **kw) -> Memory:
    """Open (or create) a long-term memory; see :class:`Memory`."""
    return Memory(path, **kw)
