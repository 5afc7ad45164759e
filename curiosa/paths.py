"""Where the shared data sets are: ``$CURIOSA_DATA`` if set, else the ``shared/data``
folder beside the repository (``<repo>/../shared/data``), else beside the working
directory. Commands take explicit folders too; this is only their default."""

from __future__ import annotations

import os
from pathlib import Path

_REPO = Path(__file__).resolve().parents[1]


def shared_data(*parts: str) -> Path:
    """Path of ``parts`` inside the shared data folder (it may not exist: the caller's
    loader then names the missing folder)."""
    env = os.environ.get("CURIOSA_DATA")
    if env:
        return Path(env).joinpath(*parts)
    for base in (_REPO.parent / "shared" / "data", Path.cwd().parent / "shared" / "data"):
        if base.is_dir():
            return base.joinpath(*parts)
    return (_REPO.parent / "shared" / "data").joinpath(*parts)
