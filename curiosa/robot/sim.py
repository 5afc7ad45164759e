"""A simulated world: a robot's head camera looking at objects on a table in a room.

Rendered by pybullet's CPU renderer (TinyRenderer, no screen, no GPU). The room has three
walls covered with photographs (the visual context: posters, shelves, whatever the
photograph shows), a floor, and a low table; objects stand on the table. The camera has
the field of view of NAO's head camera (47.6° vertically) and is placed by
:meth:`SimulatedWorld.look_at` or moved by :class:`~curiosa.robot.body.HeadMove`.

Objects are described by :class:`ObjectSpec`: boxes and cylinders wrapped in a photograph
(packets, cans, books), balls, and the meshes pybullet ships (duck, mug, soccer ball), in
colours or textures; :func:`object_catalogue` draws a varied set from a seed. Every
observation carries the truth: the visible pixels of every object, so extraction and
detection can be scored exactly (occlusion included).

Units are metres and radians; x to the right of the table, y away from the robot, z up.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..errors import DatasetError, ParameterError
from ..io import load_image
from .body import Body, BodyError, HeadMove, Observation

__all__ = ["Context", "ObjectSpec", "SimulatedWorld", "TABLE_TOP", "object_catalogue",
           "tutor_show"]

TABLE_TOP = 0.40  # height of the table's top surface
_TABLE_SIZE = (1.4, 0.9)  # table top, x and y
NAO_VFOV = 47.6  # degrees, NAO V4/V5 head camera, vertical
KINDS = ("box", "cylinder", "ball", "duck", "mug", "soccerball")
_MESHES = {  # kind -> (file in pybullet_data, texture in pybullet_data or None)
    "ball": ("textured_sphere_smooth.obj", None),
    "duck": ("duck.obj", "duckCM.png"),
    "mug": ("objects/mug.obj", None),
    "soccerball": ("soccerball.obj", None),
}
_Y_UP = ("duck",)  # meshes modelled with y up


@contextlib.contextmanager
def _quiet_stdout():
    """Silence what C code writes to file descriptor 1 (Python's ``sys.stdout`` too).

    On a terminal that is all of pybullet's chatter; into a pipe or file, C's buffered
    stdout may still hold its build-time line and write it at exit."""
    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real stdout (e.g. captured)
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _obj_bounds(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Least and greatest vertex coordinates of a Wavefront OBJ file."""
    vs = [line.split()[1:4] for line in path.read_text().splitlines()
          if line.startswith("v ")]
    if not vs:
        raise BodyError(f"{path}: no vertices in this mesh")
    a = np.asarray(vs, float)
    return a.min(axis=0), a.max(axis=0)


def _data_path() -> Path:
    try:
        import pybullet_data
    except ImportError as e:  # pragma: no cover - pybullet is a dependency
        raise BodyError("the simulator needs pybullet (pip install pybullet)") from e
    return Path(pybullet_data.getDataPath())


@dataclass(frozen=True)
class ObjectSpec:
    """An object the simulator can put on the table.

    Attributes
    ----------
    name : str
        What it is called in reports.
    kind : str
        One of ``"box"``, ``"cylinder"``, ``"ball"``, ``"duck"``, ``"mug"``,
        ``"soccerball"``.
    size : (float, float, float)
        Extent along x, y, z in metres (for meshes only the largest counts: they keep
        their proportions).
    color : (float, float, float)
        RGB in [0, 1]; multiplies the texture.
    texture : str or None
        Image wrapped around the object (a photograph crop, see ``texture_crop``); None:
        plain colour (the duck keeps its own texture).
    texture_crop : (float, float, float, float)
        The part of ``texture`` used, as fractions (x0, y0, x1, y1) of its width / height.
    """

    name: str
    kind: str
    size: tuple[float, float, float]
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    texture: str | None = None
    texture_crop: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ParameterError(f"ObjectSpec {self.name!r}: kind {self.kind!r} is not one "
                                 f"of {', '.join(KINDS)}")
        if len(self.size) != 3 or min(self.size) <= 0 or max(self.size) > 1.0:
            raise ParameterError(f"ObjectSpec {self.name!r}: size {self.size} must be three "
                                 "extents in (0, 1] metres")


@dataclass(frozen=True)
class Context:
    """The visual context of a scene: the room around the table and its light.

    Attributes
    ----------
    walls : tuple of str
        Photographs covering the wall panels (10: two rows of three on the back wall,
        two of two on each side wall); cycled when fewer.
    floor_color, table_color : (float, float, float)
        RGB in [0, 1].
    table_texture : str or None
        A photograph laid on the table as a cloth (None: the plain ``table_color``).
    light_direction : (float, float, float)
        Towards the light.
    ambient, diffuse : float
        TinyRenderer's light coefficients.
    """

    walls: tuple[str, ...]
    floor_color: tuple[float, float, float] = (0.55, 0.5, 0.45)
    table_color: tuple[float, float, float] = (0.6, 0.45, 0.3)
    table_texture: str | None = None
    light_direction: tuple[float, float, float] = (0.5, -1.0, 2.0)
    ambient: float = 0.6
    diffuse: float = 0.4


def check_frame(frame) -> tuple[int, int]:
    """A camera frame size as ``(width, height)``, from a pair or a ``"WxH"`` string: 4:3,
    and at least the 320 x 240 the perception works at
    (:data:`curiosa.extraction.PERCEPTION_SIDE`)."""
    from .._validate import parse_size
    from ..extraction import PERCEPTION_SIDE

    if isinstance(frame, str):
        fw, fh = parse_size(frame, "frame")
    else:
        try:
            fw, fh = (int(v) for v in frame)
        except (TypeError, ValueError):
            raise ParameterError(f"frame must be (width, height), got {frame!r}") from None
    side, other = PERCEPTION_SIDE, PERCEPTION_SIDE * 3 // 4
    if fw < side or fh < other or fw * 3 != fh * 4:
        raise ParameterError(f"frame {fw}x{fh}: a 4:3 frame of at least {side}x{other} is "
                             f"needed (the perception works at {side}x{other})")
    return fw, fh


def object_catalogue(n: int, textures: list[str | os.PathLike], seed: int = 0,
                     plain_share: float = 0.25) -> list[ObjectSpec]:
    """``n`` distinct objects drawn from ``seed``.

    Kinds cycle through boxes, cylinders and balls (most of them wrapped in a crop of one
    of ``textures``, each photograph used once) and the duck, mug and soccer-ball meshes;
    ``plain_share`` of the boxes, cylinders and balls are plain-coloured (the textureless
    objects keypoints struggle with). Sizes 7–16 cm.

    Parameters
    ----------
    n : int
        Number of objects.
    textures : list of path
        Photographs to wrap objects in; at least as many as textured objects.
    seed : int
        Fixes every choice.
    plain_share : float in [0, 1]
        Share of plain-coloured primitives.
    """
    if n < 1:
        raise ParameterError(f"object_catalogue: n must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    tex = [str(t) for t in textures]
    order = list(rng.permutation(len(tex))) if tex else []
    kinds = ["box", "cylinder", "box", "ball", "cylinder", "box", "duck", "mug", "soccerball"]
    out = []
    for i in range(n):
        kind = kinds[i % len(kinds)] if i < len(kinds) else str(
            rng.choice(["box", "cylinder", "box", "ball", "cylinder", "mug"]))
        hue = rng.uniform(0, 180)
        sat = rng.choice([0.0, 0.3, 0.8, 1.0])
        val = rng.uniform(0.35, 1.0)
        rgb = cv2.cvtColor(np.uint8([[[hue, sat * 255, val * 255]]]), cv2.COLOR_HSV2RGB)
        color = tuple(float(c) / 255.0 for c in rgb[0, 0])
        texture, crop = None, (0.0, 0.0, 1.0, 1.0)
        if kind in ("box", "cylinder", "ball") and rng.random() >= plain_share:
            if not order:
                raise DatasetError(f"object_catalogue: {len(tex)} texture photographs are "
                                   f"too few for {n} objects")
            texture = tex[int(order.pop())]
            color = (1.0, 1.0, 1.0)
            w, h = rng.uniform(0.45, 0.8), rng.uniform(0.45, 0.8)
            x0, y0 = rng.uniform(0, 1 - w), rng.uniform(0, 1 - h)
            crop = (float(x0), float(y0), float(x0 + w), float(y0 + h))
        elif kind in ("duck", "soccerball"):
            color = (1.0, 1.0, 1.0)
        if kind == "box":
            size = (rng.uniform(0.06, 0.12), rng.uniform(0.04, 0.09), rng.uniform(0.08, 0.16))
        elif kind == "cylinder":
            d = rng.uniform(0.05, 0.09)
            size = (d, d, rng.uniform(0.08, 0.15))
        else:
            d = rng.uniform(0.07, 0.13)
            size = (d, d, d)
        out.append(ObjectSpec(f"{kind}{i}", kind, tuple(float(s) for s in size),
                              tuple(float(c) for c in color), texture, crop))
    return out


@dataclass
class _Placed:
    spec: ObjectSpec
    label: int
    body: int
    xy: tuple[float, float] = field(default=(0.0, 0.0))


class SimulatedWorld(Body):
    """The room, the table, the objects on it and the robot's head camera.

    Parameters
    ----------
    width, height : int
        Camera frame size in pixels.
    fov : float
        Vertical field of view in degrees (NAO's head camera by default).
    noise : float
        Standard deviation of the Gaussian sensor noise added to each frame (grey levels).
    shadows : bool
        Let TinyRenderer cast shadows.
    seed : int
        Seeds the sensor noise (reset by :meth:`reset`).

    Examples
    --------
    >>> from curiosa.robot import SimulatedWorld, ObjectSpec, Context
    >>> with SimulatedWorld() as world:               # doctest: +SKIP
    ...     world.set_context(Context(walls=("a.jpg", "b.jpg")))
    ...     label = world.place(ObjectSpec("box", "box", (0.08, 0.06, 0.12)), 0.0, 0.0)
    ...     world.look_at((0.0, 0.0), distance=0.45, azimuth=0.3, height=0.3)
    ...     obs = world.observe()                      # obs.truth["labels"] == label ...
    """

    def __init__(self, width: int = 320, height: int = 240, fov: float = NAO_VFOV,
                 noise: float = 2.0, shadows: bool = True, seed: int = 0) -> None:
        if width < 16 or height < 16:
            raise ParameterError(f"SimulatedWorld: frame {width} x {height} is too small")
        if not 5.0 <= fov <= 120.0:
            raise ParameterError(f"SimulatedWorld: fov {fov} must be in [5, 120] degrees")
        with _quiet_stdout():  # pybullet prints its build time and more on fd 1
            import pybullet as pb

            self._cid = pb.connect(pb.DIRECT)
        self._pb = pb
        self.width, self.height, self.fov = int(width), int(height), float(fov)
        self.noise, self.shadows, self.seed = float(noise), bool(shadows), int(seed)
        self._tmp = tempfile.TemporaryDirectory(prefix="curiosa-sim-")
        self._textures: dict = {}
        self._shapes: dict = {}
        self._placed: dict[int, _Placed] = {}
        self._context: Context | None = None
        self._walls: list[int] = []
        self._build_room()
        self.eye = np.array([0.0, -0.5, TABLE_TOP + 0.3])
        self.pan, self.tilt = math.pi / 2, 0.5  # looking along +y, down 0.5 rad
        self._time = 0.0
        self._rng = np.random.default_rng(self.seed)

    # -- building ----------------------------------------------------------------------
    def _box(self, half, pos, rgba=(1, 1, 1, 1)) -> int:
        pb = self._pb
        vs = pb.createVisualShape(pb.GEOM_BOX, halfExtents=list(half), rgbaColor=list(rgba),
                                  physicsClientId=self._cid)
        return pb.createMultiBody(0, baseVisualShapeIndex=vs, basePosition=list(pos),
                                  physicsClientId=self._cid)

    def _build_room(self) -> None:
        self._floor = self._box((3.0, 3.0, 0.005), (0, 0, -0.005))
        tx, ty = _TABLE_SIZE
        self._table = [self._box((tx / 2, ty / 2, 0.015), (0, 0.2, TABLE_TOP - 0.015))]
        for sx in (-1, 1):
            for sy in (-1, 1):
                self._table.append(self._box(
                    (0.025, 0.025, (TABLE_TOP - 0.03) / 2),
                    (sx * (tx / 2 - 0.05), 0.2 + sy * (ty / 2 - 0.05), (TABLE_TOP - 0.03) / 2)))
        # the walls: panels of 1 m x 0.75 m, each covered by its own photograph (posters,
        # shelves...), so the background has detail at the camera's resolution; the back
        # wall 1.2 m behind the table centre, the side walls 1.5 m to either side
        self._walls = []
        for row in range(2):
            z = 0.45 + 0.75 * row
            self._walls += [self._box((0.5, 0.01, 0.375), (x, 1.4, z)) for x in (-1, 0, 1)]
            self._walls += [self._box((0.01, 0.5, 0.375), (sx * 1.5, y, z))
                            for sx in (-1, 1) for y in (0.8, -0.2)]

    def _texture(self, path: str, crop=(0.0, 0.0, 1.0, 1.0), side: int = 512) -> int:
        # resized (up, smoothly, too) to ``side``: TinyRenderer samples the nearest texel,
        # so a magnified small photograph would show square blocks with false edges
        key = (path, tuple(crop), side)
        if key not in self._textures:
            img = load_image(path)
            h, w = img.shape[:2]
            x0, y0, x1, y1 = crop
            img = img[int(y0 * h): max(int(y1 * h), int(y0 * h) + 2),
                      int(x0 * w): max(int(x1 * w), int(x0 * w) + 2)]
            s = side / max(img.shape[:2])
            img = cv2.resize(img, (max(2, round(img.shape[1] * s)),
                                   max(2, round(img.shape[0] * s))),
                             interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_CUBIC)
            f = Path(self._tmp.name) / f"tex{len(self._textures)}.png"
            cv2.imwrite(str(f), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            tid = self._pb.loadTexture(str(f), physicsClientId=self._cid)
            if tid < 0:
                raise DatasetError(f"{path}: pybullet cannot load it as a texture")
            self._textures[key] = tid
        return self._textures[key]

    def _blank(self) -> int:
        """A white texture: what a plain-coloured surface shows (colour x white)."""
        if "blank" not in self._textures:
            f = Path(self._tmp.name) / "blank.png"
            cv2.imwrite(str(f), np.full((4, 4, 3), 255, np.uint8))
            self._textures["blank"] = self._pb.loadTexture(str(f), physicsClientId=self._cid)
        return self._textures["blank"]

    def set_context(self, context: Context) -> None:
        """Cover the wall panels with ``context.walls``, colour floor and table, set the
        light."""
        pb = self._pb
        if not context.walls:
            raise ParameterError("Context: needs at least one wall photograph")
        for k, body in enumerate(self._walls):
            photo = context.walls[k % len(context.walls)]
            if not Path(photo).is_file():
                raise DatasetError(f"{photo}: no such wall photograph")
            pb.changeVisualShape(body, -1, textureUniqueId=self._texture(str(photo), side=768),
                                 rgbaColor=[1, 1, 1, 1], physicsClientId=self._cid)
        pb.changeVisualShape(self._floor, -1, rgbaColor=[*context.floor_color, 1],
                             physicsClientId=self._cid)
        for k, b in enumerate(self._table):
            if k == 0 and context.table_texture is not None:  # the top gets the cloth
                pb.changeVisualShape(b, -1, rgbaColor=[1, 1, 1, 1],
                                     textureUniqueId=self._texture(context.table_texture,
                                                                   side=1536),
                                     physicsClientId=self._cid)
            else:
                pb.changeVisualShape(b, -1, rgbaColor=[*context.table_color, 1],
                                     textureUniqueId=self._blank(),
                                     physicsClientId=self._cid)
        self._context = context

    def _visual(self, spec: ObjectSpec) -> tuple[int, float]:
        """Visual shape of ``spec`` and the height of its origin above its lowest point."""
        pb = self._pb
        if spec in self._shapes:
            return self._shapes[spec]
        sx, sy, sz = spec.size
        rgba = [*spec.color, 1.0]
        if spec.kind == "box":
            vs = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[sx / 2, sy / 2, sz / 2],
                                      rgbaColor=rgba, physicsClientId=self._cid)
            lift = sz / 2
        elif spec.kind == "cylinder":
            vs = pb.createVisualShape(pb.GEOM_CYLINDER, radius=sx / 2, length=sz,
                                      rgbaColor=rgba, physicsClientId=self._cid)
            lift = sz / 2
        else:
            mesh = _data_path() / _MESHES[spec.kind][0]
            lo, hi = _obj_bounds(mesh)
            if spec.kind in _Y_UP:  # the mesh's up is its y: stood up by the placement
                lo, hi = lo[[0, 2, 1]], hi[[0, 2, 1]]
            # meshes keep their proportions: the largest extent becomes the spec's
            s = max(spec.size) / float(np.max(hi - lo))
            vs = pb.createVisualShape(pb.GEOM_MESH, fileName=str(mesh), meshScale=[s, s, s],
                                      rgbaColor=rgba, physicsClientId=self._cid)
            lift = -float(lo[2]) * s
        if vs < 0:
            raise BodyError(f"ObjectSpec {spec.name!r}: pybullet could not build its shape")
        self._shapes[spec] = (vs, lift)
        return vs, lift

    def place(self, spec: ObjectSpec, x: float, y: float, yaw: float = 0.0,
              label: int | None = None) -> int:
        """Stand ``spec`` on the table at (x, y), turned by ``yaw``; returns its label.

        Placing an object that is already on the table moves it. ``label`` (default: the
        next free one, from 1) is what :attr:`Observation.truth` calls it.
        """
        pb = self._pb
        for lab, p in self._placed.items():
            if p.spec == spec:
                label = lab
                break
        if label is None:
            label = max(self._placed, default=0) + 1
        if label in self._placed and self._placed[label].spec != spec:
            raise ParameterError(f"place: label {label} is already "
                                 f"{self._placed[label].spec.name!r}")
        q = pb.getQuaternionFromEuler([math.pi / 2 if spec.kind in _Y_UP else 0, 0, 0])
        qz = pb.getQuaternionFromEuler([0, 0, yaw])
        _, q = pb.multiplyTransforms([0, 0, 0], qz, [0, 0, 0], q)
        if label not in self._placed:
            body = pb.createMultiBody(0, baseVisualShapeIndex=self._visual(spec)[0],
                                      basePosition=[x, y, 5.0], baseOrientation=q,
                                      physicsClientId=self._cid)
            tex_id = None
            if spec.texture is not None:
                tex_id = self._texture(spec.texture, spec.texture_crop)
            elif spec.kind in _MESHES and _MESHES[spec.kind][1] is not None:
                tex_id = self._texture(str(_data_path() / _MESHES[spec.kind][1]))
            if tex_id is not None:
                pb.changeVisualShape(body, -1, textureUniqueId=tex_id,
                                     physicsClientId=self._cid)
            self._placed[label] = _Placed(spec, label, body)
        p = self._placed[label]
        pb.resetBasePositionAndOrientation(p.body, [x, y, TABLE_TOP + self._visual(spec)[1]],
                                           q, physicsClientId=self._cid)
        p.xy = (float(x), float(y))
        return label

    def remove(self, label: int) -> None:
        """Take object ``label`` off the table."""
        if label not in self._placed:
            raise ParameterError(f"remove: no object with label {label} on the table")
        self._pb.removeBody(self._placed.pop(label).body, physicsClientId=self._cid)

    def clear(self) -> None:
        """Take every object off the table."""
        for lab in list(self._placed):
            self.remove(lab)

    @property
    def objects(self) -> dict[int, ObjectSpec]:
        """label -> spec of the objects on the table."""
        return {lab: p.spec for lab, p in self._placed.items()}

    # -- the head ----------------------------------------------------------------------
    def look_at(self, target: tuple[float, float], distance: float, azimuth: float,
                height: float) -> None:
        """Put the head ``distance`` (horizontally) from table point ``target`` at
        ``azimuth`` (0: in front, from -y; positive: from the right) and ``height`` above
        the table, looking at the point."""
        tx, ty = target
        self.eye = np.array([tx + distance * math.sin(azimuth),
                             ty - distance * math.cos(azimuth), TABLE_TOP + height])
        d = np.array([tx, ty, TABLE_TOP]) - self.eye
        self.pan = math.atan2(d[1], d[0])
        self.tilt = math.atan2(-d[2], math.hypot(d[0], d[1]))

    def _view(self):
        pb = self._pb
        d = [math.cos(self.tilt) * math.cos(self.pan), math.cos(self.tilt) * math.sin(self.pan),
             -math.sin(self.tilt)]
        view = pb.computeViewMatrix(self.eye.tolist(), (self.eye + d).tolist(), [0, 0, 1],
                                    physicsClientId=self._cid)
        proj = pb.computeProjectionMatrixFOV(self.fov, self.width / self.height, 0.02, 10.0,
                                             physicsClientId=self._cid)
        return view, proj

    # -- Body --------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> Observation:
        if seed is not None:
            self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)
        self._time = 0.0
        self.clear()
        return self.observe()

    def observe(self) -> Observation:
        pb = self._pb
        if self._cid is None:
            raise BodyError("SimulatedWorld: already closed")
        ctx = self._context or Context(walls=("",))
        view, proj = self._view()
        _, _, rgba, _, seg = pb.getCameraImage(
            self.width, self.height, view, proj, renderer=pb.ER_TINY_RENDERER,
            shadow=int(self.shadows), lightDirection=list(ctx.light_direction),
            lightAmbientCoeff=ctx.ambient, lightDiffuseCoeff=ctx.diffuse,
            lightSpecularCoeff=0.05, physicsClientId=self._cid)
        img = np.reshape(np.asarray(rgba, np.uint8), (self.height, self.width, 4))[..., :3]
        if self.noise > 0:
            img = np.clip(img + self._rng.normal(0, self.noise, img.shape), 0, 255).astype(
                np.uint8)
        else:
            img = img.copy()
        seg = np.reshape(np.asarray(seg, np.int32), (self.height, self.width))
        labels = np.zeros(seg.shape, np.int32)
        for lab, p in self._placed.items():
            labels[seg == p.body] = lab
        self._time += 1.0 / 15.0  # NAO's camera at 15 frames per second
        return Observation(img, self._time, {
            "labels": labels, "names": {lab: p.spec.name for lab, p in self._placed.items()}})

    def act(self, action: HeadMove) -> Observation:
        if not isinstance(action, HeadMove):
            raise ParameterError(f"action {action!r}: the simulated robot understands "
                                 "HeadMove")
        self.pan += float(action.pan)
        self.tilt = float(np.clip(self.tilt + action.tilt, -1.2, 1.4))
        return self.observe()

    def close(self) -> None:
        if self._cid is not None:
            self._pb.disconnect(physicsClientId=self._cid)
            self._cid = None
            self._tmp.cleanup()


def tutor_show(world: SimulatedWorld, shown: list[ObjectSpec],
               others: list[ObjectSpec] = (), views: int = 18, seed: int = 0
               ) -> Iterator[tuple[ObjectSpec, Observation]]:
    """A tutor shows the robot each object of ``shown`` in turn on the table.

    Each object stands in the middle of the table with up to two of ``others`` beside it
    and is turned ``views`` times (by 360° / ``views``) while the robot looks at it from
    one place, its head moving slightly between views (through :meth:`Body.act`, as a
    real robot's would). The world's context (walls, light) is left as it is.

    Yields
    ------
    (ObjectSpec, Observation)
        The object being shown and the robot's view of it.
    """
    if views < 1:
        raise ParameterError(f"tutor_show: views must be >= 1, got {views}")
    rng = np.random.default_rng(seed)
    others = list(others)
    for k, spec in enumerate(shown):
        world.clear()
        label = world.place(spec, 0.0, 0.15)
        picks = (rng.choice(len(others), min(2, len(others)), replace=False)
                 if others else [])
        for side, j in zip((-1.0, 1.0), picks, strict=False):
            world.place(others[int(j)], side * float(rng.uniform(0.16, 0.24)),
                        0.15 + float(rng.uniform(-0.02, 0.12)),
                        float(rng.uniform(0, 2 * math.pi)), label=label + 1 + int(j))
        world.look_at((0.0, 0.15), distance=float(rng.uniform(0.3, 0.4)),
                      azimuth=float(rng.uniform(-0.5, 0.5)),
                      height=float(rng.uniform(0.2, 0.3)))
        drift = np.zeros(2)
        for v in range(views):
            world.place(spec, 0.0, 0.15, yaw=2 * math.pi * v / views + 0.3 * k)
            step = rng.uniform(-0.02, 0.02, 2) - 0.3 * drift  # small moves, kept near
            drift += step
            yield spec, world.act(HeadMove(pan=float(step[0]), tilt=float(step[1])))
