"""curiosa: curiosity-driven autonomous knowledge acquisition (after Ramik, 2012).

Perception (thesis ch. 3): :func:`load_image`, :func:`to_sirgb`, :func:`saliency_map`,
:func:`segment`, :func:`extract_objects`.
"""

from .color import to_sirgb
from .config import CONFIGS, DEFAULT, THESIS, PerceptionConfig
from .errors import CuriosaError, DatasetError, ImageError, ParameterError
from .extraction import Extraction, Fragment, extract, extract_objects
from .io import load_image
from .saliency import center_surround, global_saliency, saliency_map
from .segmentation import segment

__version__ = "0.1.0"

__all__ = [
    "CONFIGS",
    "DEFAULT",
    "THESIS",
    "CuriosaError",
    "DatasetError",
    "Extraction",
    "Fragment",
    "ImageError",
    "ParameterError",
    "PerceptionConfig",
    "center_surround",
    "extract",
    "extract_objects",
    "global_saliency",
    "load_image",
    "saliency_map",
    "segment",
    "to_sirgb",
    "__version__",
]
