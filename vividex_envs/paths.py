"""Where data comes from: the ViViDex data directory and gymnasium-robotics' Adroit model."""

from __future__ import annotations

import os
import importlib.util
from pathlib import Path

DATA_ENV_VAR = "VIVIDEX_DATA"


def resolve_data_dir(data_dir: str | os.PathLike | None = None) -> Path | None:
    """The data directory: the argument, else ``$VIVIDEX_DATA``, else ``None`` (built-in defaults).

    Raises:
        FileNotFoundError: the directory (argument or variable) does not exist.
    """
    source = "data_dir"
    if data_dir is None:
        env = os.environ.get(DATA_ENV_VAR)
        if not env:
            return None
        data_dir, source = env, f"${DATA_ENV_VAR}"
    path = Path(data_dir).expanduser()
    if not path.is_dir():
        raise FileNotFoundError(f"{source}: data directory {str(path)!r} does not exist")
    return path.resolve()


def gymnasium_robotics_adroit_xml() -> Path | None:
    """``adroit_relocate.xml`` inside the installed gymnasium-robotics package, if installed."""
    # find_spec locates the package without importing it (its import registers all its envs).
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        return None
    root = Path(list(spec.submodule_search_locations)[0])
    path = root / "envs" / "assets" / "adroit_hand" / "adroit_relocate.xml"
    return path if path.exists() else None
