"""Run folders that never overwrite an earlier run."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path


def new_run_dir(parent: Path, name: str, now: datetime) -> Path:
    """A folder that did not exist before: ``<parent>/<date>-<time>_<name>[_k]``.

    The folder is created here (``mkdir`` without ``exist_ok``), so two runs started in the same
    second get different folders and nothing a user recorded is ever written over.
    """
    base = f"{now:%Y%m%d-%H%M%S}_{name}"
    parent.mkdir(parents=True, exist_ok=True)
    for k in range(1, 10000):
        d = parent / (base if k == 1 else f"{base}_{k}")
        try:
            d.mkdir()
        except FileExistsError:
            continue
        return d
    raise RuntimeError(f"could not create a new run folder under {parent}")
