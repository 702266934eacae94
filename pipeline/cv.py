"""`gpmpc cv`: Hydra entry point around `gpmpc.stages.cv.run` (imported after the config is composed and
checked, so that a bad value fails at once). Grouped: both studies' CSVs and figures replace their targets together
at the end, or none does (cv keeps no mid-run state: a failed or interrupted run is simply run again)."""

import hydra
from omegaconf import DictConfig

from gpmpc.resources import conf_dir
from pipeline._entry import run_stage


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> object:
    return run_stage("cv", "gpmpc.stages.cv:run", cfg, grouped=True)


if __name__ == "__main__":
    main()
