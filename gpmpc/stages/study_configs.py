"""The config a study run must have been made with (``study.config_checked_variants``).

A variant listed there is made with nothing but ``experiment=<study experiment> controller=<c>
trajectory.seed=<s> paths.variant=<its suffix>`` (plus the content overrides given to this `gpmpc study` call, as for
`gpmpc tabulate`: :func:`gpmpc.stages.variants.run_overrides`). A log of such a run whose recorded config differs
from that composition in the evaluate identity (e.g. another horizon or weights, a shorter run) is of another
experiment setup: `gpmpc study` lists it as a ``mismatch`` instead of pairing it with the others. The other
variants are made with settings of their own (the Makefile's online dictionary or multi GP) and are not checked.
"""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, OmegaConf

from gpmpc.stages.variants import compose_config, recorded_config_diff, run_overrides


class ExpectedConfigs:
    """The expected config of each checked run, one composition per (experiment, controller)."""

    def __init__(self, cfg: DictConfig, checked: frozenset[str]) -> None:
        self.checked = checked
        self.overrides = run_overrides(cfg)
        self.paths = OmegaConf.to_container(cfg.paths, resolve=True)
        self._base: dict[tuple[str, str], DictConfig] = {}

    def expected(self, record: dict[str, Any], suffix: str) -> DictConfig | None:
        """The config ``record``'s run should have (None: its variant is not checked)."""
        if record["variant"] not in self.checked:
            return None
        key = (record["experiment"], record["controller"])
        if key not in self._base:
            self._base[key] = compose_config((f"experiment={key[0]}", f"controller={key[1]}", *self.overrides))
        out = self._base[key].copy()
        OmegaConf.set_struct(out, False)
        out.trajectory.seed = int(record["seed"])
        for name, value in {**self.paths, "variant": suffix}.items():
            out.paths[name] = value
        return out

    def mismatch(self, record: dict[str, Any], suffix: str, recorded: dict[str, Any]) -> str:
        """The settings where the log's recorded config differs from the expected one ("" when none or unchecked)."""
        expected = self.expected(record, suffix)
        if expected is None:
            return ""
        diff = recorded_config_diff(recorded, expected)
        shown = ", ".join(f"{k} {v!r}" for k, v in list(diff.items())[:5])
        return f"made with other settings ({shown}{' ...' if len(diff) > 5 else ''})" if diff else ""
