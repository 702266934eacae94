"""A stage's command line checked before the stage is imported: Hydra's own parser and composition, errors as
:class:`~gpmpc.errors.ConfigError` naming the key (exit 2 at once, instead of a Hydra traceback after the imports).

Sweep values (``a,b``, ``choice(...)``, ``glob(...)``, ``range(...)``) and ``hydra.*`` settings are left to Hydra and
its launcher, which check them as they expand the sweep; every other override is composed once with the schema
(:mod:`gpmpc.config_schema`) and compared with the defaults of its config groups (:mod:`gpmpc.stages.config_check`;
null only where conf/ allows it, :mod:`gpmpc.stages.conf_keys`).
"""

from __future__ import annotations

from dataclasses import fields

from omegaconf import OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException

from gpmpc.config_schema import RootSchema, register_schema
from gpmpc.errors import ConfigError
from gpmpc.resources import conf_dir
from gpmpc.stages.code_targets import check_config_targets, check_override_targets
from gpmpc.stages.config_check import check_against_defaults, group_overrides, unknown_key_fix

#: what OmegaConf raises for a key the config does not have (``Key 'x' is not in struct``)
UNKNOWN_KEY = (ConfigKeyError, ConfigAttributeError)

#: Hydra flags after which this check steps aside (another config, or no run at all).
OWN_CONFIG_FLAGS = ("config_path", "config_name", "config_dir", "experimental_rerun", "shell_completion")


def plain_overrides(args: list[str]) -> list[str] | None:
    """The overrides of ``args`` that are neither sweeps nor Hydra settings; None when Hydra's flags select another
    config or the command does not compose one (help, info, shell completion)."""
    from hydra._internal.utils import get_args_parser
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    parsed, extra = get_args_parser().parse_known_args(args)
    if parsed.help or parsed.hydra_help or parsed.info or any(getattr(parsed, f) for f in OWN_CONFIG_FLAGS):
        return None
    lines = [*parsed.overrides, *(a for a in extra if not a.startswith("-"))]
    try:
        overrides = OverridesParser.create().parse_overrides(lines)
    except HydraException as err:
        raise ConfigError(
            "command line", str(err).splitlines()[0], "write overrides as key=value (see `gpmpc <stage> --help`)"
        ) from err
    check_override_targets(overrides)  # every override, sweeps and hydra.* included: no foreign code named
    return [o.input_line for o in overrides if not o.is_sweep_override() and not o.is_hydra_override()]


def check_command_line(args: list[str]) -> None:
    """Raise ConfigError for the first override of ``args`` that does not compose or does not fit the config."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import ConfigCompositionException, MissingConfigException

    overrides = plain_overrides(args)
    if overrides is None:
        return
    register_schema()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        try:
            cfg = compose(config_name="config", overrides=overrides, return_hydra_config=True)
        except MissingConfigException as err:
            group = str(err.missing_cfg_file).split("/", 1)[0]
            choice = str(err.missing_cfg_file).split("/", 1)[-1]
            raise ConfigError(
                group,
                f"unknown {group} '{choice}'",
                f"choose one of {sorted(err.options or [])} (files in conf/{group}/)",
            ) from err
        except ConfigCompositionException as err:
            raise _composition_error(err, _siblings_of(err, overrides)) from err
        choices = cfg.hydra.runtime.choices
        reference = compose(config_name="config", overrides=list(group_overrides(choices)))
    with_hydra = OmegaConf.to_container(cfg, resolve=False)
    hydra_part = with_hydra.pop("hydra", None)
    check_config_targets(with_hydra, hydra_part)
    check_against_defaults(OmegaConf.create(with_hydra), reference, OmegaConf.to_container(choices))


def _siblings_of(err: Exception, overrides: list[str]) -> list[str]:
    """The settings beside an unknown dotted key (``gp.methd``): the keys of its parent in the composition without
    the overrides of that key (inside the caller's Hydra context); [] when there is none."""
    from hydra import compose

    cause = err.__cause__
    key = str(getattr(cause, "full_key", None) or "")
    if not isinstance(cause, UNKNOWN_KEY) or "." not in key:
        return []
    rest = [o for o in overrides if o.lstrip("+~").split("=", 1)[0] != key]
    try:
        parent = OmegaConf.select(compose(config_name="config", overrides=rest), key.rsplit(".", 1)[0])
    except Exception:  # noqa: BLE001 -- only a hint: the original error is reported either way
        return []
    return sorted(str(k) for k in parent.keys()) if OmegaConf.is_dict(parent) else []


def _composition_error(err: Exception, siblings: list[str] | None = None) -> ConfigError:
    cause = err.__cause__ if isinstance(err.__cause__, OmegaConfBaseException) else None
    key = str(getattr(cause, "full_key", None) or "command line")
    where = str(err).splitlines()[0]
    if isinstance(cause, UNKNOWN_KEY):
        name = key.rsplit(".", 1)[-1]
        known = [f.name for f in fields(RootSchema)] if "." not in key else list(siblings or [])
        return ConfigError(key, f"unknown setting '{name}' ({where})", unknown_key_fix(name, known, "." in key))
    problem = str(cause).splitlines()[0] if cause is not None else where
    return ConfigError(
        key,
        f"{problem} ({where})",
        f"give {key} a value of the type documented in conf/ (`gpmpc <stage> --cfg job` prints the composed config)",
    )
