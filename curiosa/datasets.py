"""Salient-object datasets stored as an image folder and a mask folder (ECSSD, MSRA10K,
DUTS, SOD, ... layout).

A dataset is a folder holding ``images/`` and one mask folder (``masks/``, or ``GT/``,
``gt/``, ``ground_truth_mask/``, ``groundtruth/``); an image and its mask share a file stem
(``0001.jpg`` <-> ``0001.png``). Masks are read as 8-bit grey and binarised at ``>= 128``.
Nothing is resized: an image and its mask of different sizes is an error naming the file.

Train/test split (spec §5, the thesis's protocol: train on 10 %, test on the other 90 %)
-----------------------------------------------------------------------------------------
The stems are sorted as strings (``sorted()``, so ``0001 < 0002 < ... < 1000`` and, for
SOD, ``100075 < 100080 < ... < 15004``); the image at position ``i`` of that order goes to
**train** when ``i % 10 == 0`` (positions 0, 10, 20, ...) and to **test** otherwise. So
``train`` holds ``ceil(n / 10)`` images, the split is the same on every machine, does not
depend on a random seed, and matches the "every 10th by sorted name" calibration set of
spec §11. ``split("all")`` is the whole dataset.

Example
-------
>>> ds = load_dataset("/data/saliency/ECSSD")           # doctest: +SKIP
>>> test = ds.split("test"); len(test)                   # doctest: +SKIP
900
>>> image, mask = test.pair(0)                           # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from .errors import DatasetError, ImageError
from .io import IMAGE_SUFFIXES, load_image

#: Folder names accepted for the images, in order of preference.
IMAGE_DIRS = ("images", "Images", "imgs", "Imgs", "image", "Image")
#: Folder names accepted for the ground-truth masks, in order of preference.
MASK_DIRS = (
    "masks",
    "Masks",
    "mask",
    "GT",
    "gt",
    "ground_truth_mask",
    "groundtruth",
    "GroundTruth",
)
#: Every ``TRAIN_EVERY``-th image of the sorted stems is in the training split.
TRAIN_EVERY = 10
SPLITS = ("train", "test", "all")
_MAX_LISTED = 12  # how many offending files an error message names


def _split_positions(n: int, split: str) -> list[int]:
    if split == "all":
        return list(range(n))
    if split == "train":
        return [i for i in range(n) if i % TRAIN_EVERY == 0]
    if split == "test":
        return [i for i in range(n) if i % TRAIN_EVERY != 0]
    raise DatasetError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")


def _names(items: Sequence[str]) -> str:
    items = list(items)
    shown = ", ".join(items[:_MAX_LISTED])
    more = len(items) - _MAX_LISTED
    return shown + (f" ... and {more} more" if more > 0 else "")


def load_mask(path: str | os.PathLike) -> np.ndarray:
    """Read a ground-truth mask file as an (H, W) bool array (grey level ``>= 128``).

    Colour masks are converted to grey first (ITU-R 601 luma), 1-bit masks read as 0/255,
    16-bit masks scaled to 8 bits.

    Raises
    ------
    curiosa.DatasetError
        The file is missing, empty, not an image or corrupt; the message names it.
    """
    p = Path(path)
    if not p.is_file():
        raise DatasetError(f"{p}: mask file not found")
    try:
        with Image.open(p) as im:
            im.load()
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                a = np.asarray(im).astype(np.float64)
                grey = a / 257.0 if a.max() > 255 else a
            else:
                grey = np.asarray(im.convert("L"))
    except UnidentifiedImageError:
        raise DatasetError(f"{p}: mask is not an image file (unrecognised format)") from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise DatasetError(f"{p}: corrupt or truncated mask ({exc})") from None
    return np.ascontiguousarray(grey >= 128)


@dataclass(frozen=True)
class SaliencyDataset:
    """A list of (image file, mask file) pairs; arrays are read only when asked for.

    Build one with :func:`load_dataset`. ``len(ds)``, ``ds[i]`` (the pair of paths) and
    iteration (over ``(image, mask)`` arrays) work as expected.

    Attributes
    ----------
    name : str
        The dataset's name (its folder name unless given).
    root : Path
        The dataset folder.
    image_paths, mask_paths : tuple of Path
        Paired files, in the order of :attr:`stems`.
    stems : tuple of str
        File stems, sorted.
    split_name : str
        ``"all"`` for the whole dataset, or the split this object is.
    """

    name: str
    root: Path
    image_paths: tuple[Path, ...]
    mask_paths: tuple[Path, ...]
    split_name: str = "all"

    @property
    def stems(self) -> tuple[str, ...]:
        return tuple(p.stem for p in self.image_paths)

    @property
    def names(self) -> tuple[str, ...]:
        """Same as :attr:`stems`: the image names (file stems)."""
        return self.stems

    def __len__(self) -> int:
        return len(self.image_paths)

    def __getitem__(self, i: int) -> tuple[Path, Path]:
        return self.image_paths[i], self.mask_paths[i]

    def __iter__(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        for i in range(len(self)):
            yield self.pair(i)

    def __repr__(self) -> str:
        return (
            f"SaliencyDataset(name={self.name!r}, root={str(self.root)!r}, "
            f"split={self.split_name!r}, n={len(self)})"
        )

    def pair(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Image ``i`` and its mask.

        Returns
        -------
        image : (H, W, 3) uint8 RGB
        mask : (H, W) bool, True on the salient object

        Raises
        ------
        curiosa.DatasetError
            A file is unreadable, or the image and mask sizes differ (the message names the
            files and both sizes).
        """
        if not -len(self) <= i < len(self):
            raise IndexError(f"image index {i} out of range for {len(self)} images")
        return load_pair(self.image_paths[i], self.mask_paths[i])

    load = pair

    def split(self, split: str = "test") -> SaliencyDataset:
        """The ``"train"`` (every 10th sorted stem, 10 %), ``"test"`` (the other 90 %) or
        ``"all"`` part of this dataset (see the module docs). Splitting a split is an error
        unless it is ``"all"``."""
        if split not in SPLITS:
            raise DatasetError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")
        if split == "all":
            return self
        if self.split_name != "all":
            raise DatasetError(
                f"{self.name}: already the {self.split_name!r} split; split the whole dataset"
            )
        idx = _split_positions(len(self), split)
        return SaliencyDataset(
            self.name,
            self.root,
            tuple(self.image_paths[i] for i in idx),
            tuple(self.mask_paths[i] for i in idx),
            split,
        )

    def head(self, n: int | None) -> SaliencyDataset:
        """The first ``n`` pairs (all when ``n`` is None or larger than the dataset)."""
        if n is None or n >= len(self):
            return self
        if n < 1:
            raise DatasetError(f"limit must be >= 1, got {n}")
        return SaliencyDataset(
            self.name, self.root, self.image_paths[:n], self.mask_paths[:n], self.split_name
        )

    def check(self, decode: bool = False) -> None:
        """Open every file and compare image and mask sizes; raise one error listing all
        problems.

        Parameters
        ----------
        decode : bool
            Decode every pixel (finds truncated files; about 3 ms per image) instead of
            reading only the headers (finds non-images and size mismatches; fast).

        Raises
        ------
        curiosa.DatasetError
            Naming every unreadable file and every pair whose sizes differ.
        """
        bad: list[str] = []
        for ip, mp in zip(self.image_paths, self.mask_paths, strict=True):
            sizes = []
            for p in (ip, mp):
                try:
                    with Image.open(p) as im:
                        if decode:
                            im.load()
                        sizes.append(im.size)
                except UnidentifiedImageError:
                    bad.append(f"{p.name}: not an image file")
                except (OSError, SyntaxError, ValueError) as exc:
                    bad.append(f"{p.name}: unreadable ({exc})")
            if len(sizes) == 2 and sizes[0] != sizes[1]:
                (iw, ih), (mw, mh) = sizes
                bad.append(f"{ip.name} is {iw}x{ih} but its mask {mp.name} is {mw}x{mh}")
        if bad:
            raise DatasetError(
                f"{self.root}: {len(bad)} problem(s) with the files: "
                + "; ".join(bad[:50])
                + (f"; ... and {len(bad) - 50} more" if len(bad) > 50 else "")
            )


def load_pair(
    image_path: str | os.PathLike, mask_path: str | os.PathLike
) -> tuple[np.ndarray, np.ndarray]:
    """Read one image (RGB uint8) and its mask (bool), checking that the sizes agree.

    Raises
    ------
    curiosa.DatasetError
        Either file unreadable, or sizes that differ (naming both files and sizes).
    """
    try:
        image = load_image(image_path)
    except ImageError as exc:
        raise DatasetError(str(exc)) from None
    mask = load_mask(mask_path)
    if image.shape[:2] != mask.shape:
        raise DatasetError(
            f"{image_path}: image is {image.shape[1]}x{image.shape[0]} but its mask "
            f"{mask_path} is {mask.shape[1]}x{mask.shape[0]} (masks are not resized)"
        )
    return image, mask


def _find_dir(root: Path, candidates: Sequence[str], what: str) -> Path:
    for name in candidates:
        d = root / name
        if d.is_dir():
            return d
    present = sorted(q.name for q in root.iterdir() if q.is_dir())
    raise DatasetError(
        f"{root}: no {what} folder (looked for {', '.join(candidates)}; "
        f"found {', '.join(present) if present else 'no folder'})"
    )


def _files_by_stem(folder: Path, what: str) -> dict[str, Path]:
    out: dict[str, Path] = {}
    dups: list[str] = []
    for q in sorted(folder.iterdir()):
        if q.name.startswith(".") or not q.is_file() or q.suffix.lower() not in IMAGE_SUFFIXES:
            continue
        if q.stem in out:
            dups.append(f"{out[q.stem].name} / {q.name}")
            continue
        out[q.stem] = q
    if dups:
        raise DatasetError(f"{folder}: two {what} files share a stem: {_names(dups)}")
    if not out:
        raise DatasetError(f"{folder}: holds no {what} file (suffixes {', '.join(IMAGE_SUFFIXES)})")
    return out


def load_dataset(
    root: str | os.PathLike,
    name: str | None = None,
    *,
    check: bool = True,
) -> SaliencyDataset:
    """Open a dataset folder: ``images/`` plus a mask folder with matching file stems.

    Parameters
    ----------
    root : str or path-like
        The dataset folder.
    name : str, optional
        Name used in reports; defaults to the folder's name.
    check : bool
        Read every file's header (not its pixels) and compare image and mask sizes, so
        that a non-image file or a size mismatch is reported now rather than half-way
        through an evaluation. Costs about 0.1 ms per file.

    Returns
    -------
    SaliencyDataset
        The whole dataset (``split_name == "all"``), pairs sorted by stem.

    Raises
    ------
    curiosa.DatasetError
        The folder, its image folder or its mask folder is missing or empty; images
        without a mask or masks without an image (both listed by name); two files with one
        stem in a folder; and, with ``check``, unreadable files and size mismatches.
    """
    r = Path(root)
    if not r.exists():
        raise DatasetError(f"{r}: no such dataset folder")
    if not r.is_dir():
        raise DatasetError(f"{r}: is a file; a dataset is a folder with images/ and masks/")
    img_dir = _find_dir(r, IMAGE_DIRS, "image")
    mask_dir = _find_dir(r, MASK_DIRS, "mask")
    images = _files_by_stem(img_dir, "image")
    masks = _files_by_stem(mask_dir, "mask")
    no_mask = sorted(set(images) - set(masks))
    no_image = sorted(set(masks) - set(images))
    if no_mask or no_image:
        parts = []
        if no_mask:
            parts.append(
                f"{len(no_mask)} image(s) in {img_dir.name}/ without a mask in "
                f"{mask_dir.name}/: {_names([images[s].name for s in no_mask])}"
            )
        if no_image:
            parts.append(
                f"{len(no_image)} mask(s) in {mask_dir.name}/ without an image in "
                f"{img_dir.name}/: {_names([masks[s].name for s in no_image])}"
            )
        raise DatasetError(f"{r}: unpaired files: " + "; ".join(parts))
    stems = sorted(images)
    ds = SaliencyDataset(
        name or r.resolve().name,
        r,
        tuple(images[s] for s in stems),
        tuple(masks[s] for s in stems),
    )
    if check:
        ds.check(decode=False)
    return ds
