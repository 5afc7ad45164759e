"""curiosa: curiosity-driven autonomous knowledge acquisition (after Ramik, 2012).

Perception (thesis ch. 3): :func:`load_image`, :func:`to_sirgb`, :func:`saliency_map`,
:func:`segment`, :func:`extract_objects`; evaluation: :func:`load_dataset`,
:func:`thesis_prf`; visual memory: :class:`FragmentGrouper`, :class:`Memory`; words:
:class:`WordLearner` (the last three are imported on first use).
"""

from .color import to_sirgb
from .config import CONFIGS, DEFAULT, THESIS, PerceptionConfig
from .datasets import SaliencyDataset, load_dataset
from .errors import CuriosaError, DatasetError, ImageError, ParameterError
from .extraction import Extraction, Fragment, extract, extract_objects, extract_objects_scaled
from .io import load_image
from .metrics import thesis_prf
from .saliency import center_surround, global_saliency, saliency_map
from .segmentation import segment

__version__ = "0.1.0"

_LAZY = {
    "FragmentGrouper": ("curiosa.grouping", "FragmentGrouper"),
    "Memory": ("curiosa.memory", "Memory"),
    "MemoryFileError": ("curiosa.memory", "MemoryFileError"),
    "KeypointDetector": ("curiosa.detectors.keypoints", "KeypointDetector"),
    "WordLearner": ("curiosa.semantics", "WordLearner"),
}


def __getattr__(name: str):
    # Heavier units load on first use so that ``import curiosa`` stays quick.
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'curiosa' has no attribute {name!r}")


__all__ = [
    "CONFIGS",
    "DEFAULT",
    "THESIS",
    "CuriosaError",
    "DatasetError",
    "Extraction",
    "Fragment",
    "FragmentGrouper",
    "KeypointDetector",
    "Memory",
    "MemoryFileError",
    "SaliencyDataset",
    "WordLearner",
    "ImageError",
    "ParameterError",
    "PerceptionConfig",
    "center_surround",
    "extract",
    "extract_objects",
    "extract_objects_scaled",
    "global_saliency",
    "load_dataset",
    "load_image",
    "saliency_map",
    "segment",
    "thesis_prf",
    "to_sirgb",
    "__version__",
]
