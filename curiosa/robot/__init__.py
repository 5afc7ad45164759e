"""The robot (thesis ch. 5): the body interface and the bodies that implement it.

:class:`Body` is what behaviour code drives: ``observe()`` a frame, ``act(HeadMove(...))``.
:class:`SimulatedWorld` (pybullet, headless) and :class:`Webcam` implement it.
"""

from .body import Body, BodyError, HeadMove, Observation, Webcam
from .sim import Context, ObjectSpec, SimulatedWorld, object_catalogue, tutor_show

__all__ = ["Body", "BodyError", "Context", "HeadMove", "ObjectSpec", "Observation",
           "SimulatedWorld", "Webcam", "object_catalogue", "tutor_show"]
