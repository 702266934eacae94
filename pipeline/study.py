"""`gpmpc study`: Hydra entry point around `gpmpc.stages.study.run` (imported after the config is composed and checked,
so that a bad value fails at once). Grouped: runs.csv, summary.csv, missing.csv and the figures replace the earlier ones
together at the end or not at all; the stage only reads evaluation logs, nothing of it must persist mid-run (with no
usable run it writes missing.csv alone before it fails, see gpmpc/stages/study.py)."""

import hydra
from omegaconf import DictConfig

from gpmpc.resources import conf_dir
from pipeline._entry import run_stage


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> object:
    return run_stage("study", "gpmpc.stages.study:run", cfg, grouped=True)


if __name__ == "__main__":
    main()
