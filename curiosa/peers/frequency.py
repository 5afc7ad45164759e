"""Frequency- and spectrum-based saliency peers.

- :func:`frequency_tuned`: Achanta, Hemami, Estrada & Süsstrunk, "Frequency-tuned salient
  region detection", CVPR 2009 (the peer of thesis §3.4.3), in numpy/OpenCV.
- :func:`spectral_residual`: Hou & Zhang, "Saliency detection: a spectral residual
  approach", CVPR 2007, through OpenCV's ``cv2.saliency`` (contrib).
- :func:`fine_grained`: Montabone & Soto, "Human detection using a mobile platform and
  novel features derived from a visual saliency mechanism", IVC 2010, through OpenCV.
"""

from __future__ import annotations

import cv2
import numpy as np

from ._common import as_rgb_image, normalize, rgb_to_lab

# Achanta 2009 blur the image with a 5x5 separable binomial kernel [1 4 6 4 1] / 16.
_BINOMIAL5 = (np.array([1.0, 4.0, 6.0, 4.0, 1.0], np.float32) / np.float32(16.0)).reshape(-1, 1)


def frequency_tuned(image: np.ndarray) -> np.ndarray:
    """Frequency-tuned saliency (Achanta et al. 2009).

    ``S(x) = || mean_Lab - (G * I_Lab)(x) ||``: the Euclidean distance in CIE L*a*b*
    between the image's mean colour and each pixel of the image blurred by a 5x5
    binomial (Gaussian) kernel, min–max scaled to [0, 1].

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image (greyscale, RGBA and float images in [0, 1] are converted).

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
        1 is most salient; all zeros for a uniform image.

    Raises
    ------
    curiosa.ImageError
        If ``image`` is not an image array.
    """
    img = as_rgb_image(image)
    lab = rgb_to_lab(img)
    mean = lab.reshape(-1, 3).mean(axis=0, dtype=np.float64).astype(np.float32)
    blur = cv2.sepFilter2D(lab, -1, _BINOMIAL5, _BINOMIAL5, borderType=cv2.BORDER_REFLECT)
    blur -= mean
    sal = np.sqrt(np.einsum("ijk,ijk->ij", blur, blur))
    return normalize(sal)


def _opencv_static(image: np.ndarray, factory) -> np.ndarray:
    img = as_rgb_image(image)
    bgr = np.ascontiguousarray(img[:, :, ::-1])
    ok, sal = factory().computeSaliency(bgr)
    if not ok or sal is None:  # pragma: no cover - OpenCV reports failure
        return np.zeros(img.shape[:2], np.float32)
    sal = np.asarray(sal, dtype=np.float32)
    if sal.shape != img.shape[:2]:
        sal = cv2.resize(sal, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_LINEAR)
    return normalize(sal)


def spectral_residual(image: np.ndarray) -> np.ndarray:
    """Spectral-residual saliency (Hou & Zhang 2007), OpenCV's implementation.

    OpenCV computes it on a 64x64 greyscale thumbnail (log-amplitude spectrum minus its
    local average, back-transformed with the original phase), then resizes and blurs;
    the map is resized to the image and min–max scaled.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
    """
    return _opencv_static(image, cv2.saliency.StaticSaliencySpectralResidual_create)


def fine_grained(image: np.ndarray) -> np.ndarray:
    """Fine-grained static saliency (Montabone & Soto 2010), OpenCV's implementation.

    Centre–surround differences of the intensity image at several scales computed with
    integral images, at full resolution; min–max scaled.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
    """
    return _opencv_static(image, cv2.saliency.StaticSaliencyFineGrained_create)
