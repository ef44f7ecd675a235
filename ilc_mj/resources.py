"""Where the MJCF models and task files are.

In a source checkout they are the top-level ``models/`` and ``tasks/`` folders; in an
installed wheel they ship as ``ilc_mj/_data/models`` and ``ilc_mj/_data/tasks``
(pyproject.toml maps them). An editable install has no ``_data`` and so reads the
checkout's folders, the files being edited.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    for candidate in (_PACKAGE / "_data" / name, _PACKAGE.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"ilc_mj: cannot find the {name}/ folder next to {_PACKAGE}")


def models_dir() -> Path:
    """Returns the folder holding the MJCF models."""
    return _data_dir("models")


def tasks_dir() -> Path:
    """Returns the folder holding the task TOML files."""
    return _data_dir("tasks")


def model_path(stem: str) -> Path:
    """Returns the path of ``models/<stem>.xml``."""
    return models_dir() / f"{stem}.xml"
