"""`gpmpc train`: Hydra entry point around `gpmpc.stages.train.run` (imported after the config is composed and
checked, so that a bad value fails at once)."""

import hydra
from omegaconf import DictConfig

from gpmpc.resources import conf_dir
from pipeline._entry import run_stage


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> object:
    return run_stage("train", "gpmpc.stages.train:run", cfg, grouped=True)


if __name__ == "__main__":
    main()
