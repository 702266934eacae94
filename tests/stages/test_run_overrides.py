"""`tabulate.run_overrides` is checked as the command line is (gpmpc/stages/variants.checked_run_overrides)."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from gpmpc.errors import ConfigError
from gpmpc.stages.variants import checked_run_overrides


@pytest.mark.parametrize(
    "given, field, problem",
    [
        (["seed=abc"], "tabulate.run_overrides (seed)", "could not be converted to Integer"),
        (["controller.mpc.horizn=3"], "tabulate.run_overrides", "unknown setting 'horizn'"),
        (["experiment.duration=nan"], "tabulate.run_overrides (experiment.duration)", "not finite"),
        (["+hydra.callbacks.x._target_=os.system"], "tabulate.run_overrides[0]", "Hydra's own settings"),
        (["seed=1", "experiment=ur10e_joint"], "tabulate.run_overrides[1]", "selects what tabulate sets itself"),
        ("seed=1", "tabulate.run_overrides", "expected a list of overrides"),
    ],
)
def test_bad_run_overrides_name_the_field(given, field, problem):
    with pytest.raises(ConfigError) as err:
        checked_run_overrides(OmegaConf.create({"v": given}).v)
    assert err.value.field.startswith(field) and problem in err.value.problem


def test_good_run_overrides_pass_unchanged():
    given = OmegaConf.create({"v": ["seed=1", "gp.iterations=2000"]}).v
    assert checked_run_overrides(given) == ("seed=1", "gp.iterations=2000")
