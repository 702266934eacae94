"""What the shipped ``conf/`` says about each setting: which ones may be null, and which every option of a group sets.

Both are read from the YAML files themselves (scanned once per process, :func:`conf_files`), never from a list of
fields kept in Python. A file ``conf/<group>/<name>.yaml`` holds keys under ``<group>.`` (``conf/hydra/launcher/x.yaml``
under ``hydra.launcher.``) unless its first line is ``# @package _global_`` (the experiments: keys of several groups
at the root); ``conf/config.yaml`` holds root keys.

**Null.** A setting may be set to null (on the command line, or by a ``--config-dir`` file) only when

(a) its reference value, the composition of the same config-group choices without value overrides, is null;
(b) it is a mapping (null there means "none of these"; the caller handles it);
(c) a file of this composition sets that config path to null;
(d) a file of this composition documents what null does there: the comment on the key's own line (with the
    comment-only lines below it aligned with its ``#``) or the comment block directly above the key (comment-only
    lines at the key's own indentation, up to a blank or any other line) contains the word ``null``; or
(e) a shipped file feeds the setting into a key that takes null: ``key: ${oc.select:<setting>,null}``, or
    ``key: ${<setting>}`` where that file sets ``key`` to null or documents null for it (``tuning.jerk_weight`` is
    documented where gp_mpc.yaml reads it).

The files of a composition are ``conf/config.yaml``, each chosen group option (``conf/trajectory/trefoil.yaml`` for
``trajectory=trefoil``), the experiments the chosen experiment's defaults list includes, and the options a file's
defaults list places elsewhere (``- /gp@methods.vfe: vfe`` in cv/default.yaml: gp/vfe.yaml's keys at
``cv.methods.vfe``). Documentation in another option of the same group does not count: ``trajectory.centre: null``
means "at FK(q0)" in lissajous3d.yaml, which the trefoil's code does not read. Null anywhere else is refused by
:func:`gpmpc.stages.config_check.check_against_defaults`, naming the field and a value to give.

**Required keys.** :func:`required_keys`: the config paths that every shipped option of a group of two or more
options sets (for the experiments, with the experiments each includes; entries of the open maps left out; the
``hydra/*`` groups are Hydra's). A composition lacking one (a
``--config-dir`` experiment with only ``experiment: {name: my_exp, duration: 0.5}``) is refused before a stage reads
it, instead of a ``Key 'q0_deg' is not in struct`` traceback.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

from gpmpc.resources import conf_dir

#: The first line of a file whose keys are at the root of the config (Hydra's package header).
GLOBAL_PACKAGE = "# @package _global_"
_NULL_WORD = re.compile(r"\bnull\b")
_PLAIN_FEED = re.compile(r"^\$\{\s*([A-Za-z_][\w.]*)\s*\}$")
_SELECT_NULL_FEED = re.compile(r"^\$\{\s*oc\.select\s*:\s*([A-Za-z_][\w.]*)\s*,\s*null\s*\}$")
_NULL_TAG = "tag:yaml.org,2002:null"


@dataclass(frozen=True)
class ConfFile:
    """What one YAML file under conf/ sets, as full config paths."""

    rel: str  #: path relative to conf/, e.g. "controller/gp_mpc.yaml"
    group: str  #: "controller", "hydra/launcher"; "" for conf/config.yaml
    option: str  #: the file's stem
    root: str  #: the config path its keys lie under ("controller"; "" for a root or _global_ file)
    keys: frozenset[str]  #: every key it sets (mappings and leaves)
    nulls: frozenset[str]  #: keys it sets to null (c)
    documented: frozenset[str]  #: keys whose comments mention null (d)
    plain_feeds: tuple[tuple[str, str], ...]  #: (key, source) of ``key: ${source}``
    select_feeds: frozenset[str]  #: sources of ``key: ${oc.select:source,null}``
    lines: Mapping[str, str]  #: key -> its source line without the comment (for messages)
    includes: tuple[str, ...]  #: options of its own group its defaults list includes (``- planar2_train``)
    choices: tuple[tuple[str, str], ...]  #: (group, option) of its defaults list
    mounts: tuple[tuple[str, str, str], ...]  #: (group, option, config path) of ``- /gp@methods.vfe: vfe`` entries


def _comment_start(line: str) -> int:
    """Column of the ``#`` that starts the line's comment (outside quotes, at the start or after a blank); -1: none."""
    quote = ""
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"" and (i == 0 or line[i - 1] in " \t[{,:"):
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1] in " \t"):
            return i
    return -1


def _comment_only(line: str) -> int:
    """Column of the ``#`` of a comment-only line; -1 for any other line."""
    stripped = line.lstrip()
    return len(line) - len(stripped) if stripped.startswith("#") else -1


def key_comments(lines: list[str], row: int, column: int) -> list[str]:
    """The comments documenting the key at ``lines[row]``, column ``column``: its line's comment with the
    comment-only lines below aligned with it, and the comment-only lines directly above at the key's indentation."""
    out: list[str] = []
    start = _comment_start(lines[row])
    if start >= 0:
        out.append(lines[row][start:])
        below = row + 1
        while below < len(lines) and _comment_only(lines[below]) == start:
            out.append(lines[below])
            below += 1
    above = row - 1
    while above >= 0 and _comment_only(lines[above]) == column:
        out.append(lines[above])
        above -= 1
    return out


def _parse_defaults(node: yaml.Node, root: str) -> tuple[tuple[str, ...], tuple, tuple]:
    """(same-group includes, (group, option) choices, (group, option, config path) mounts) of a defaults list."""
    includes: list[str] = []
    choices: list[tuple[str, str]] = []
    mounts: list[tuple[str, str, str]] = []
    for item in node.value if isinstance(node, yaml.SequenceNode) else ():
        if isinstance(item, yaml.ScalarNode):
            if item.value != "_self_" and "/" not in item.value:
                includes.append(item.value)
        elif isinstance(item, yaml.MappingNode):
            for k, v in item.value:
                group = str(k.value).removeprefix("override").strip().lstrip("/")
                if not isinstance(v, yaml.ScalarNode) or v.tag == _NULL_TAG:
                    continue
                if "@" in group:  # a group option placed at a package of its own, relative to this file's
                    group, _, package = group.partition("@")
                    mounts.append((group, str(v.value), f"{root}.{package}" if root else package))
                else:
                    choices.append((group, str(v.value)))
    return tuple(includes), tuple(choices), tuple(mounts)


def scan_file(path: Path, conf: Path) -> ConfFile:
    """The keys, nulls, null documentation and feeds of one YAML file under ``conf``."""
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    rel = path.relative_to(conf).as_posix()
    group = "/".join(path.relative_to(conf).parent.parts)
    root = "" if not group or (lines and lines[0].strip() == GLOBAL_PACKAGE) else group.replace("/", ".")
    keys: set[str] = set()
    nulls: set[str] = set()
    documented: set[str] = set()
    plain: list[tuple[str, str]] = []
    select: set[str] = set()
    source_lines: dict[str, str] = {}
    includes: tuple[str, ...] = ()
    choices: tuple[tuple[str, str], ...] = ()
    mounts: tuple[tuple[str, str, str], ...] = ()

    def walk(node: yaml.Node, prefix: str) -> None:
        nonlocal includes, choices, mounts
        for knode, vnode in node.value:
            key = str(knode.value)
            if prefix == root and key == "defaults":
                includes, choices, mounts = _parse_defaults(vnode, root)
                continue
            full = f"{prefix}.{key}" if prefix else key
            keys.add(full)
            row, column = knode.start_mark.line, knode.start_mark.column
            code = lines[row][: _comment_start(lines[row])] if _comment_start(lines[row]) >= 0 else lines[row]
            source_lines[full] = code.strip()
            if any(_NULL_WORD.search(c) for c in key_comments(lines, row, column)):
                documented.add(full)
            if isinstance(vnode, yaml.MappingNode):
                walk(vnode, full)
            elif isinstance(vnode, yaml.ScalarNode):
                if vnode.tag == _NULL_TAG:
                    nulls.add(full)
                elif (m := _SELECT_NULL_FEED.match(vnode.value)) is not None:
                    select.add(m.group(1))
                elif (m := _PLAIN_FEED.match(vnode.value)) is not None:
                    plain.append((full, m.group(1)))

    node = yaml.compose(text, Loader=yaml.SafeLoader)
    if isinstance(node, yaml.MappingNode):
        walk(node, root)
    return ConfFile(
        rel,
        group,
        path.stem,
        root,
        frozenset(keys),
        frozenset(nulls),
        frozenset(documented),
        tuple(plain),
        frozenset(select),
        source_lines,
        includes,
        choices,
        mounts,
    )


@lru_cache(maxsize=4)
def _scan(conf: str) -> tuple[ConfFile, ...]:
    root = Path(conf)
    return tuple(scan_file(p, root) for p in sorted(root.rglob("*.yaml")))


def conf_files(conf: Path | None = None) -> tuple[ConfFile, ...]:
    """Every YAML file of the shipped ``conf/`` (or ``conf``), scanned once per process."""
    return _scan(str((conf or conf_dir()).resolve()))


def _by_option(files: Iterable[ConfFile]) -> dict[tuple[str, str], ConfFile]:
    return {(f.group, f.option): f for f in files}


def _with_includes(files: dict[tuple[str, str], ConfFile], group: str, option: str) -> list[ConfFile]:
    """The file of ``group``/``option`` and those of the same group its defaults list includes (recursively)."""
    out: list[ConfFile] = []
    todo = [option]
    while todo:
        f = files.get((group, todo.pop()))
        if f is not None and f not in out:
            out.append(f)
            todo.extend(f.includes)
    return out


def default_choices(experiment: str | None, conf: Path | None = None) -> dict[str, str]:
    """The group choices of ``experiment=<experiment>`` alone: conf/config.yaml's defaults list, then those of the
    experiment file and of the experiments it includes (for a caller that does not know the run's own choices)."""
    files = _by_option(conf_files(conf))
    root = files.get(("", "config"))
    out = dict(root.choices) if root else {}
    if experiment is not None:
        out["experiment"] = experiment
        for f in reversed(_with_includes(files, "experiment", experiment)):
            out.update(f.choices)
    return out


def composition_files(choices: Mapping[str, Any], conf: Path | None = None) -> list[tuple[ConfFile, str]]:
    """The shipped files a composition with these group ``choices`` is made of (see the module docstring), each
    with the config path its keys land under (its own root, or where a defaults entry ``/gp@methods.vfe`` puts
    it)."""
    files = _by_option(conf_files(conf))
    chosen = [f for f in (files.get(("", "config")),) if f is not None]
    for group, option in choices.items():
        if option is not None:
            chosen.extend(_with_includes(files, str(group), str(option)))
    out = [(f, f.root) for f in chosen]
    for f in chosen:
        for group, option, package in f.mounts:
            out.extend((m, package) for m in _with_includes(files, group, option))
    return out


def _moved(paths: Iterable[str], root: str, target: str) -> set[str]:
    """``paths`` under ``root`` moved to ``target``."""
    if root == target:
        return set(paths)
    return {target + p[len(root) :] for p in paths if p == root or p.startswith(root + ".")}


@lru_cache(maxsize=1)
def _fed_nullable(conf: str) -> frozenset[str]:
    out: set[str] = set()
    for f in _scan(conf):
        out |= f.select_feeds
        out |= {source for key, source in f.plain_feeds if key in f.documented or key in f.nulls}
    return frozenset(out)


def nullable_paths(choices: Mapping[str, Any], conf: Path | None = None) -> frozenset[str]:
    """The config paths that rules (c) and (d) of the module docstring let be null in this composition."""
    out: set[str] = set(_fed_nullable(str((conf or conf_dir()).resolve())))
    for f, target in composition_files(choices, conf):
        out |= _moved(f.nulls | f.documented, f.root, target)
    return frozenset(out)


@dataclass(frozen=True)
class RequiredKey:
    path: str  #: full config path
    example: str  #: a shipped file that sets it and its line there


@lru_cache(maxsize=1)
def _required(conf: str, open_maps: tuple[str, ...]) -> dict[str, tuple[RequiredKey, ...]]:
    files = _scan(conf)
    by_option = _by_option(files)
    out: dict[str, tuple[RequiredKey, ...]] = {}
    for group in sorted({f.group for f in files if f.group and not f.group.startswith("hydra")}):
        options = [f for f in files if f.group == group]
        if len(options) < 2:  # one file is no evidence of what an option of the group must set
            continue
        sets = [set().union(*(g.keys for g in _with_includes(by_option, group, f.option))) for f in options]
        common = set.intersection(*sets) if sets else set()
        common = {p for p in common if not any(p == m or p.startswith(m + ".") for m in open_maps)}
        first = options[0]
        where = {p: next(g for g in _with_includes(by_option, group, first.option) if p in g.keys) for p in common}
        out[group] = tuple(
            RequiredKey(p, f"conf/{where[p].rel}: {where[p].lines.get(p, p.rsplit('.', 1)[-1] + ': ...')}")
            for p in sorted(common)
        )
    return out


def required_keys(open_maps: tuple[str, ...] = (), conf: Path | None = None) -> dict[str, tuple[RequiredKey, ...]]:
    """{group: the config paths every shipped option of it sets}, entries of ``open_maps`` left out."""
    return _required(str((conf or conf_dir()).resolve()), tuple(open_maps))
