"""The spherical interpretation of RGB (siRGB, thesis §3.3.1, spec §1).

A pixel's RGB vector is written in spherical coordinates: its length ``l`` is the
intensity, its two angles (zenith ``theta`` from the blue axis and azimuth ``phi`` in the
red–green plane) are the chromaticity, which does not change when the light gets brighter
or dimmer (shadows, shading). All three are rescaled to [0, 255].
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._validate import as_rgb_image

_ANGLE_SCALE = 255.0 / (math.pi / 2.0)
_INTENSITY_SCALE = 1.0 / math.sqrt(3.0)
# Black has no direction; it gets the chromaticity of the grey axis (R = G = B) so that it
# behaves as achromatic everywhere (spec §1).
BLACK_THETA = float(math.acos(1.0 / math.sqrt(3.0)) * _ANGLE_SCALE)
BLACK_PHI = float(math.pi / 4.0 * _ANGLE_SCALE)


@numba.njit(cache=True, nogil=True, fastmath=True, inline="always")
def _atan2_first_quadrant(y, x):
    """atan2(y, x) for x, y >= 0, polynomial (max error 1e-5 rad), branch-free so the
    pixel loop vectorises."""
    mx = max(x, y)
    mn = min(x, y)
    z = mn / mx if mx > 0.0 else np.float32(0.0)
    z2 = z * z
    a = z * (
        np.float32(0.99997726)
        + z2
        * (
            np.float32(-0.33262347)
            + z2
            * (
                np.float32(0.19354346)
                + z2
                * (
                    np.float32(-0.11643287)
                    + z2 * (np.float32(0.05265332) + z2 * np.float32(-0.01172120))
                )
            )
        )
    )
    return a if y <= x else np.float32(math.pi / 2.0) - a


#: Fast-math flags of the pixel kernel: no NaN/inf/signed-zero care and fused
#: multiply-adds, but exact division and square root (approximate reciprocals would move
#: the angles by up to 3e-5, and every threshold downstream with them).
_PIXEL_MATH = {"nnan", "ninf", "nsz", "contract"}


@numba.njit(cache=True, nogil=True, fastmath=_PIXEL_MATH)
def _sirgb_kernel(img, theta, phi, lum, sat):
    # One flat loop over the interleaved pixels: with (y, x, c) indexing the loop did not
    # vectorise and cost 6x more.
    h, w = img.shape[0], img.shape[1]
    n = h * w
    flat = img.reshape(n * 3)
    th = theta.reshape(n)
    ph = phi.reshape(n)
    lu = lum.reshape(n)
    sa = sat.reshape(n)
    ascale = np.float32(_ANGLE_SCALE)
    iscale = np.float32(_INTENSITY_SCALE)
    bt = np.float32(BLACK_THETA)
    bp = np.float32(BLACK_PHI)
    for i in range(n):
        r = np.float32(flat[3 * i])
        g = np.float32(flat[3 * i + 1])
        b = np.float32(flat[3 * i + 2])
        rg = math.sqrt(r * r + g * g)
        norm = math.sqrt(r * r + g * g + b * b)
        black = norm == 0.0
        # theta = arccos(B / |RGB|) = atan2(|RG|, B); phi = atan2(G, R).
        t = _atan2_first_quadrant(rg, b) * ascale
        p = _atan2_first_quadrant(g, r) * ascale
        th[i] = bt if black else min(t, np.float32(255.0))
        ph[i] = bp if black else min(p, np.float32(255.0))
        lu[i] = norm * iscale
        sa[i] = (max(r, max(g, b)) - min(r, min(g, b))) * np.float32(1.0 / 255.0)


def sirgb_and_saturation(
    image: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """siRGB channels and the RGB saturation in one pass.

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image.

    Returns
    -------
    theta, phi, l : (H, W) float32 ndarrays in [0, 255]
        Zenith, azimuth and intensity.
    saturation : (H, W) float32 ndarray in [0, 1]
        ``(max(R, G, B) - min(R, G, B)) / 255``, the ``C_c`` of Eq. 3.
    """
    img = np.ascontiguousarray(as_rgb_image(image))
    h, w = img.shape[:2]
    theta = np.empty((h, w), np.float32)
    phi = np.empty((h, w), np.float32)
    lum = np.empty((h, w), np.float32)
    sat = np.empty((h, w), np.float32)
    _sirgb_kernel(img, theta, phi, lum, sat)
    return theta, phi, lum, sat


def to_sirgb(image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Convert an RGB image to siRGB (spherical RGB).

    ``l = |RGB| / sqrt(3)``, ``phi = atan2(G, R)``, ``theta = arccos(B / |RGB|)``; the
    angles (in [0, pi/2]) are scaled by ``255 / (pi/2)``. Black pixels, which have no
    chromaticity, get that of the grey axis (``BLACK_THETA``, ``BLACK_PHI``).

    Parameters
    ----------
    image : (H, W, 3) uint8 ndarray
        RGB image, as returned by :func:`curiosa.load_image`.

    Returns
    -------
    theta, phi, l : (H, W) float32 ndarrays in [0, 255]
        Zenith angle, azimuth angle and intensity. White is (BLACK_THETA, BLACK_PHI, 255).

    Examples
    --------
    >>> import numpy as np
    >>> theta, phi, l = to_sirgb(np.full((8, 8, 3), 255, np.uint8))
    >>> round(float(l[0, 0]))
    255
    """
    theta, phi, lum, _ = sirgb_and_saturation(image)
    return theta, phi, lum


def saturation(image: np.ndarray) -> np.ndarray:
    """RGB saturation ``(max - min) / 255`` of each pixel, (H, W) float32 in [0, 1]."""
    img = as_rgb_image(image).astype(np.int16)
    return ((img.max(axis=2) - img.min(axis=2)) / np.float32(255.0)).astype(np.float32)
