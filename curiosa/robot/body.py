"""The body interface: what the behaviour code sees of a robot, a camera or the simulator.

Modelled on Gymnasium's environments, reduced to what the thesis's robot does: it looks
(:meth:`Body.observe`) and it moves its head (:meth:`Body.act` with a :class:`HeadMove`).
The simulated world (:class:`curiosa.robot.sim.SimulatedWorld`) and a plain camera
(:class:`Webcam`) implement it, so code written against :class:`Body` never knows which one
it drives. A simulator also knows the truth (which object each pixel shows); it puts it in
:attr:`Observation.truth`, which real bodies leave ``None``.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from ..errors import CuriosaError, ParameterError

__all__ = ["Body", "BodyError", "HeadMove", "Observation", "Webcam"]


class BodyError(CuriosaError, RuntimeError):
    """A body that cannot do what it was asked (no camera, closed, an unknown action)."""


@dataclass
class Observation:
    """What a body perceives at one instant.

    Attributes
    ----------
    image : (H, W, 3) uint8 ndarray
        The camera frame, RGB.
    time : float
        Seconds since the body was reset (simulated time for the simulator).
    truth : dict or None
        Only from a simulator: ``"labels"``, an (H, W) int32 array with the label of the
        object each pixel shows (0 where no object), and ``"names"``, label -> name.
    """

    image: np.ndarray = field(repr=False)
    time: float = 0.0
    truth: dict | None = field(default=None, repr=False)


@dataclass(frozen=True)
class HeadMove:
    """Turn the head (the camera) by ``pan`` and ``tilt`` radians, relative to now.

    Positive pan turns left, positive tilt looks down.
    """

    pan: float = 0.0
    tilt: float = 0.0


class Body(ABC):
    """A camera on something that may move it. Use as a context manager to close it."""

    @abstractmethod
    def reset(self, seed: int | None = None) -> Observation:
        """Start again (the simulator rebuilds its world from ``seed``); the first view."""

    @abstractmethod
    def observe(self) -> Observation:
        """The current camera frame."""

    @abstractmethod
    def act(self, action: HeadMove) -> Observation:
        """Carry out ``action``; the frame seen afterwards."""

    def close(self) -> None:  # noqa: B027 - bodies without resources need not override
        """Release the camera / simulator."""

    def __enter__(self) -> Body:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Webcam(Body):
    """A camera read through OpenCV (``cv2.VideoCapture``): a body that cannot move.

    Parameters
    ----------
    device : int or str
        Camera index (``/dev/videoN``) or a video file / stream URL.
    """

    def __init__(self, device: int | str = 0) -> None:
        import cv2

        self.device = device
        self._cap = cv2.VideoCapture(device)
        if not self._cap.isOpened():
            raise BodyError(f"camera {device!r}: cannot be opened (no such device or file)")
        self._t0 = time.monotonic()

    def reset(self, seed: int | None = None) -> Observation:
        self._t0 = time.monotonic()
        return self.observe()

    def observe(self) -> Observation:
        import cv2

        if self._cap is None:
            raise BodyError(f"camera {self.device!r}: already closed")
        ok, frame = self._cap.read()
        if not ok or frame is None:
            raise BodyError(f"camera {self.device!r}: no frame (end of stream or unplugged)")
        return Observation(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB),
                           time.monotonic() - self._t0)

    def act(self, action: HeadMove) -> Observation:
        if not isinstance(action, HeadMove):
            raise ParameterError(f"action {action!r}: a Webcam understands only HeadMove")
        if action.pan or action.tilt:
            raise BodyError(f"camera {self.device!r}: has no motors, cannot carry out "
                            f"{action}")
        return self.observe()

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None
