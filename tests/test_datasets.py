"""Image/mask folder datasets: pairing, errors, split."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from curiosa import DatasetError
from curiosa.datasets import TRAIN_EVERY, load_dataset, load_mask


def _make(root: Path, stems, mask_dir: str = "masks", size=(24, 16)) -> Path:
    (root / "images").mkdir(parents=True, exist_ok=True)
    (root / mask_dir).mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    w, h = size
    for s in stems:
        img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        Image.fromarray(img).save(root / "images" / f"{s}.jpg")
        m = np.zeros((h, w), np.uint8)
        m[: h // 2, : w // 2] = 255
        m[-1, -1] = 127  # below the 128 cut
        m[-1, -2] = 128  # at the cut
        Image.fromarray(m).save(root / mask_dir / f"{s}.png")
    return root


def test_load_and_pair(tmp_path):
    ds = load_dataset(_make(tmp_path / "set", ["b", "a", "c"]))
    assert len(ds) == 3
    assert ds.stems == ("a", "b", "c")
    assert ds.name == "set"
    img, mask = ds.pair(1)
    assert img.shape == (16, 24, 3) and img.dtype == np.uint8
    assert mask.dtype == bool and mask.shape == (16, 24)
    assert mask[0, 0] and not mask[-1, -1] and mask[-1, -2]
    assert mask.sum() == 8 * 12 + 1
    assert ds.load(1)[1].sum() == mask.sum()
    assert len(list(ds)) == 3
    assert ds[0][0].name == "a.jpg"
    with pytest.raises(IndexError):
        ds.pair(3)


@pytest.mark.parametrize("mask_dir", ["GT", "ground_truth_mask"])
def test_other_mask_folder_names(tmp_path, mask_dir):
    ds = load_dataset(_make(tmp_path / "set", ["x", "y"], mask_dir=mask_dir))
    assert ds.mask_paths[0].parent.name == mask_dir


def test_missing_folders(tmp_path):
    with pytest.raises(DatasetError, match="no such dataset folder"):
        load_dataset(tmp_path / "nope")
    root = _make(tmp_path / "set", ["a"])
    for f in (root / "masks").iterdir():
        f.unlink()
    (root / "masks").rmdir()
    with pytest.raises(DatasetError, match=r"no mask folder .*masks.*GT.*found images"):
        load_dataset(root)
    (root / "masks").mkdir()
    with pytest.raises(DatasetError, match="holds no mask file"):
        load_dataset(root)


def test_unpaired_files_named_both_ways(tmp_path):
    root = _make(tmp_path / "set", ["a", "b", "c"])
    (root / "masks" / "b.png").unlink()
    (root / "images" / "c.jpg").unlink()
    with pytest.raises(DatasetError) as info:
        load_dataset(root)
    msg = str(info.value)
    assert "unpaired" in msg
    assert "1 image(s) in images/ without a mask" in msg and "b.jpg" in msg
    assert "1 mask(s) in masks/ without an image" in msg and "c.png" in msg


def test_corrupt_file_named(tmp_path):
    root = _make(tmp_path / "set", ["a", "b"])
    (root / "images" / "b.jpg").write_bytes(b"this is not a jpeg")
    with pytest.raises(DatasetError, match=r"b\.jpg: not an image"):
        load_dataset(root)
    ds = load_dataset(root, check=False)  # found only when read
    ds.pair(0)
    with pytest.raises(DatasetError, match=r"b\.jpg"):
        ds.pair(1)
    (root / "masks" / "a.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    with pytest.raises(DatasetError, match=r"a\.png"):
        load_mask(root / "masks" / "a.png")


def test_truncated_image_found_by_decoding_check(tmp_path):
    root = _make(tmp_path / "set", ["a"], size=(64, 48))
    p = root / "images" / "a.jpg"
    p.write_bytes(p.read_bytes()[:300])
    with pytest.raises(DatasetError, match=r"a\.jpg"):
        load_dataset(root, check=False).check(decode=True)


def test_size_mismatch_named_not_resized(tmp_path):
    root = _make(tmp_path / "set", ["a", "b"])
    Image.fromarray(np.zeros((10, 10), np.uint8)).save(root / "masks" / "b.png")
    with pytest.raises(DatasetError, match=r"b\.jpg is 24x16 but its mask b\.png is 10x10"):
        load_dataset(root)
    with pytest.raises(DatasetError, match="not resized"):
        load_dataset(root, check=False).pair(1)


def test_duplicate_stems(tmp_path):
    root = _make(tmp_path / "set", ["a"])
    Image.fromarray(np.zeros((16, 24, 3), np.uint8)).save(root / "images" / "a.png")
    with pytest.raises(DatasetError, match="share a stem"):
        load_dataset(root)


def test_split_deterministic_and_proportions(tmp_path):
    stems = [f"{i:04d}" for i in range(1, 26)]
    ds = load_dataset(_make(tmp_path / "set", reversed(stems)), check=False)
    train, test, whole = ds.split("train"), ds.split("test"), ds.split("all")
    assert TRAIN_EVERY == 10
    assert train.stems == ("0001", "0011", "0021")  # sorted positions 0, 10, 20
    assert len(train) == 3 and len(test) == 22 and whole is ds
    assert set(train.stems).isdisjoint(test.stems)
    assert sorted(train.stems + test.stems) == stems
    again = load_dataset(tmp_path / "set", check=False)
    assert again.split("train").stems == train.stems
    assert again.split("test").stems == test.stems
    assert test.split_name == "test"
    assert test.head(4).stems == test.stems[:4] and test.head(None) is test
    with pytest.raises(DatasetError, match="unknown split"):
        ds.split("validation")
    with pytest.raises(DatasetError, match="already the 'test' split"):
        test.split("train")


def test_real_ecssd_split_is_ten_percent():
    root = Path(__file__).resolve().parents[2] / "shared" / "data" / "saliency" / "ECSSD"
    if not root.is_dir():
        pytest.skip("ECSSD not available")
    ds = load_dataset(root, check=False)
    assert len(ds) == 1000
    train = ds.split("train")
    assert len(train) == 100 and len(ds.split("test")) == 900
    assert train.stems[:3] == ("0001", "0011", "0021")
