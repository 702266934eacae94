"""Files shipped with the package: the Hydra configuration (``conf/``) and the robot descriptions (``data/robots/``).

In a checkout (editable install) they are the repository's own folders; in an installed wheel they are package data
under ``gpmpc/_conf`` and ``gpmpc/_robots`` (pyproject.toml maps the two folders to these names); the installed copy
is used where it exists, the checkout's otherwise.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path, PurePosixPath

from gpmpc.errors import ConfigError, MissingInputError

PACKAGE_DIR = Path(__file__).resolve().parent
#: (folder in an installed wheel, folder in a checkout) of each shipped resource; the wheel's copy wins if present.
CONF_DIRS = (PACKAGE_DIR / "_conf", PACKAGE_DIR.parent / "conf")
ROBOTS_DIRS = (PACKAGE_DIR / "_robots", PACKAGE_DIR.parent / "data" / "robots")
#: How configs name a shipped robot description: relative to the repository root, e.g. data/robots/ur10e.urdf.
ROBOTS_PREFIX = PurePosixPath("data/robots")


def _first_dir(candidates: tuple[Path, ...], what: str) -> Path:
    for folder in candidates:
        if folder.is_dir():
            return folder
    raise MissingInputError(candidates[-1], f"pip install gpmpc (a checkout or wheel without {what})")


def conf_dir() -> Path:
    """The Hydra configuration folder (``conf/`` of the checkout, or the installed package's copy)."""
    return _first_dir(CONF_DIRS, "conf/")


def choice_names(group: str) -> set[str]:
    """The choices of a config group (the files of ``conf/<group>/``)."""
    return {p.stem for p in (conf_dir() / group).glob("*.yaml")}


def experiment_names() -> set[str]:
    """The experiments there are (the files of ``conf/experiment/``)."""
    return choice_names("experiment")


def known_choice(group: str, name: object, field: str) -> str:
    """``name`` when it is a choice of ``conf/<group>/``, else ConfigError naming ``field`` (a name is also a part
    of the data and results paths: no other text may reach a path)."""
    known = choice_names(group)
    if str(name) not in known:
        raise ConfigError(field, f"unknown {group} '{name}'", f"choose one of {sorted(known)}")
    return str(name)


def known_experiment(name: object, field: str) -> str:
    """:func:`known_choice` of the experiments."""
    return known_choice("experiment", name, field)


def robots_dir() -> Path:
    """The robot-description folder (``data/robots/`` of the checkout, or the installed package's copy)."""
    return _first_dir(ROBOTS_DIRS, "data/robots/")


def shipped_path(relative: str | Path) -> Path:
    """A path given relative to the repository root: ``data/robots/...`` is looked up among the shipped robot
    descriptions, anything else relative to the folder holding ``gpmpc/`` (the checkout)."""
    rel = PurePosixPath(Path(relative).as_posix())
    if rel.parts[: len(ROBOTS_PREFIX.parts)] == ROBOTS_PREFIX.parts:
        return robots_dir().joinpath(*rel.parts[len(ROBOTS_PREFIX.parts) :])
    return PACKAGE_DIR.parent / Path(relative)


def version() -> str:
    """The installed distribution's version (pyproject.toml)."""
    try:
        return importlib.metadata.version("gpmpc")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed: run `pip install -e .`)"
