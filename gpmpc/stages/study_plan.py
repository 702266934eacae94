"""The runs `gpmpc study` reads (:class:`StudyPlan`), from ``cfg.study`` (conf/study/default.yaml); a malformed or
unknown setting is a ConfigError naming its field (gpmpc/stages/study.py reads the runs)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gpmpc.errors import ConfigError
from gpmpc.resources import choice_names, experiment_names
from gpmpc.stages.config_check import refuse_repeats


@dataclass(frozen=True)
class StudyPlan:
    """The runs a study reads: ``systems`` label -> experiment, ``controllers``, ``baseline`` (one of them),
    ``seeds``, ``variants`` label -> file-stem suffix pattern with ``{seed}``, ``baseline_variant`` (None: same),
    ``scope`` variant label -> (systems, controllers) it is run for (a label not in it: every one),
    ``config_checked`` the variants whose runs' recorded configs are compared with their composition."""

    systems: dict[str, str]
    controllers: list[str]
    baseline: str
    seeds: list[int]
    variants: dict[str, str]
    baseline_variant: str | None
    scope: dict[str, tuple[list[str], list[str]]] = field(default_factory=dict)
    config_checked: frozenset[str] = frozenset()

    def in_scope(self, label: str, system: str, controller: str) -> bool:
        systems, controllers = self.scope.get(label, (list(self.systems), self.controllers))
        return system in systems and controller in controllers

    def expected(self, results_dir: Path) -> list[dict[str, Any]]:
        """One record per expected run: its keys, seed and log path."""
        return [
            {
                "system": system,
                "experiment": exp,
                "controller": ctrl,
                "variant": label,
                "seed": seed,
                "log": str(results_dir / exp / f"{ctrl}{pattern.format(seed=seed)}.mcap"),
            }  # fmt: skip
            for system, exp in self.systems.items()
            for label, pattern in self.variants.items()
            for ctrl in self.controllers
            if self.in_scope(label, system, ctrl)
            for seed in self.seeds
        ]


def _mapping(s: DictConfig, key: str, example: str) -> dict[str, str]:
    node = s.get(key)
    if not isinstance(node, DictConfig) or not len(node):
        raise ConfigError(f"study.{key}", f"expected a non-empty mapping, got {node!r}", f"e.g. {example}")
    out = {}
    for k, v in node.items():
        if not isinstance(v, str) or not v:
            raise ConfigError(f"study.{key}.{k}", f"expected a non-empty string, got {v!r}", f"e.g. {example}")
        out[str(k)] = v
    return out


def _names(s: DictConfig, key: str, example: str, null_ok: bool = False) -> list[str]:
    """The list ``study.<key>`` as strings (null: [] where ``null_ok``); ConfigError for anything else."""
    node = s.get(key)
    if node is None and null_ok:
        return []
    if not (OmegaConf.is_list(node) or isinstance(node, list)):
        raise ConfigError(f"study.{key}", f"expected a list, got {node!r}", f"e.g. {example}")
    return [str(v) for v in node]


def plan_from_config(s: DictConfig) -> StudyPlan:
    """The study of ``cfg.study``; a malformed setting is a ConfigError naming its field."""
    systems = _mapping(s, "systems", "{planar2: study_planar2}")
    include = s.get("include")
    if include is not None:
        unknown = [str(i) for i in include if str(i) not in systems]
        if unknown or not len(include):
            raise ConfigError(
                "study.include",
                f"{unknown or 'an empty list'}: not labels of study.systems {sorted(systems)}",
                "null (every system) or e.g. study.include=[planar2]",
            )
        systems = {k: v for k, v in systems.items() if k in {str(i) for i in include}}
    known = experiment_names()
    for label, exp in systems.items():
        if exp not in known:
            raise ConfigError(
                f"study.systems.{label}", f"no experiment '{exp}' (conf/experiment/)", "e.g. study_planar2"
            )
    controllers = _names(s, "controllers", "[linear_mpc, gp_mpc]")
    if not controllers:
        raise ConfigError("study.controllers", "is empty", "e.g. [linear_mpc, gp_mpc]")
    refuse_repeats(controllers, "study.controllers", "list each once, e.g. [linear_mpc, gp_mpc]")
    known_ctrl = choice_names("controller")
    unknown = [c for c in controllers if c not in known_ctrl]
    if unknown:
        raise ConfigError(
            "study.controllers",
            f"unknown controller(s) {unknown} (conf/controller/)",
            f"choose among {sorted(known_ctrl)}, e.g. study.controllers=[linear_mpc,gp_mpc]",
        )
    baseline = str(s.get("baseline"))
    if baseline not in controllers:
        raise ConfigError("study.baseline", f"'{baseline}' is not one of study.controllers {controllers}", "linear_mpc")
    n, first = s.get("n_references"), s.get("first_seed")
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ConfigError("study.n_references", f"expected an integer >= 1, got {n!r}", "e.g. study.n_references=20")
    if not isinstance(first, int) or isinstance(first, bool) or first < 0:
        raise ConfigError("study.first_seed", f"expected an integer >= 0, got {first!r}", "e.g. 0")
    variants = _mapping(s, "variants", "{thesis: _r{seed}}")
    for label, pattern in variants.items():
        try:
            ok = pattern.format(seed=0) != pattern.format(seed=1)
        except (KeyError, IndexError, ValueError):
            ok = False
        if not ok:
            raise ConfigError(
                f"study.variants.{label}",
                f"the suffix pattern {pattern!r} must contain {{seed}} (and no other field)",
                "e.g. _r{seed}, the paths.variant the sweep gave (_r${trajectory.seed})",
            )
    bv = s.get("baseline_variant")
    if bv is not None and str(bv) not in variants:
        raise ConfigError("study.baseline_variant", f"'{bv}' is not a label of study.variants", "null or e.g. thesis")
    checked = _names(s, "config_checked_variants", "[thesis]", null_ok=True)
    unknown = [v for v in checked if v not in variants]
    if unknown:
        raise ConfigError(
            "study.config_checked_variants",
            f"unknown variants {unknown}",
            f"choose among {sorted(variants)} (study.variants), e.g. [thesis]",
        )
    seeds = list(range(first, first + n))
    scope = _variant_scope(s, variants, systems, controllers)
    bv = None if bv is None else str(bv)
    return StudyPlan(systems, controllers, baseline, seeds, variants, bv, scope, frozenset(checked))


def _variant_scope(
    s: DictConfig, variants: dict[str, str], systems: dict[str, str], controllers: list[str]
) -> dict[str, tuple[list[str], list[str]]]:
    """study.variant_scope: variant label -> {systems: [...], controllers: [...]} (either key left out: all); the
    systems left out by study.include drop out."""
    node = s.get("variant_scope") or {}
    out = {}
    for label, entry in node.items():
        field_ = f"study.variant_scope.{label}"
        if str(label) not in variants:
            raise ConfigError(field_, f"'{label}' is not a label of study.variants", f"one of {sorted(variants)}")
        if not isinstance(entry, DictConfig) or set(entry.keys()) - {"systems", "controllers"}:
            raise ConfigError(
                field_,
                f"expected {{systems: [...], controllers: [...]}}, got {entry!r}",
                "e.g. {controllers: [gp_mpc]}",
            )
        sys_ = [str(x) for x in entry.get("systems", list(systems))]
        every = _mapping(s, "systems", "{planar2: study_planar2}")
        if [x for x in sys_ if x not in every]:
            raise ConfigError(
                f"{field_}.systems",
                f"{[x for x in sys_ if x not in every]} not labels of study.systems {sorted(every)}",
                "e.g. [ur10e_joint]",
            )
        ctrl = [str(x) for x in entry.get("controllers", controllers)]
        unknown = [x for x in ctrl if x not in controllers]
        if unknown:
            raise ConfigError(
                f"{field_}.controllers", f"{unknown} not in study.controllers {controllers}", "e.g. [gp_mpc]"
            )
        out[str(label)] = ([x for x in sys_ if x in systems], ctrl)
    return out
