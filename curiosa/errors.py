"""Exceptions raised by curiosa.

Every error a user can cause with bad input derives from :class:`CuriosaError`, so a
caller can catch them all, and each message names the thing at fault (the file, the
parameter, the word) and the problem with it.
"""

from __future__ import annotations


class CuriosaError(Exception):
    """Base class of every error curiosa raises on purpose."""


class ImageError(CuriosaError, ValueError):
    """An image file or array that curiosa cannot use (missing, empty, corrupt, too small,
    wrong type or shape)."""


class ParameterError(CuriosaError, ValueError):
    """A parameter outside its documented range or of the wrong kind."""


class DatasetError(CuriosaError, ValueError):
    """A dataset folder that is missing, empty or inconsistent."""
