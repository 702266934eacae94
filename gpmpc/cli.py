"""`gpmpc <stage> [hydra overrides...]`: dispatch to the stage's Hydra entry point in ``pipeline/``."""

from __future__ import annotations

import importlib
import os
import sys
from contextlib import nullcontext

from gpmpc.errors import ConfigError
from gpmpc.process_tree import workers_stop_with_us
from gpmpc.resources import conf_dir, version

STAGES = {  # stage -> (what it does, what it writes)
    "collect": ("run the linear MPC in simulation and log the data", "data/<experiment>/collect.mcap"),
    "train": ("fit the residual GP on a collected log", "data/<experiment>/gp_<method>.npz"),
    "cv": ("K-fold CV: method comparison and M~ sweep", "results/<experiment>/cv_*.csv, results/figures/"),
    "evaluate": ("closed-loop run of a controller", "results/<experiment>/<controller>.mcap"),
    "tabulate": ("tables and figures from the evaluation logs", "results/tables.{md,csv}, results/figures/"),
    "aggregate": ("one table of a sweep's (or a glob's) runs", "results/aggregate/{runs,summary,failed}.csv"),
    "study": ("generalisation study: GP-MPC vs linear MPC", "results/study/{runs,summary}.csv, figures"),
    "bench": ("benchmarks: `gpmpc bench solver` | `gpmpc bench gp`", "results/bench/{solver,gp_training}.json"),
}
BENCH_TARGETS = ("solver", "gp")
#: seconds a sweep interrupted by SIGINT / SIGTERM waits for its workers' stages to unwind before it kills them
SWEEP_STOP_GRACE_S = 30.0


def usage() -> str:
    lines = [
        "usage: gpmpc <stage> [key=value ...] [-m for a Hydra multirun sweep]",
        "       gpmpc --version",
        "",
        "stages (`gpmpc <stage> --help` says more):",
    ]
    lines += [f"  {name:<9} {text:<48} -> {out}" for name, (text, out) in STAGES.items()]
    lines += [
        "",
        "examples:",
        "  gpmpc collect experiment=planar2_train",
        "  gpmpc train experiment=planar2_train gp=svgp gp.iterations=2000",
        "  gpmpc evaluate -m experiment=planar2_train,planar2_test controller=linear_mpc,gp_mpc",
        "  gpmpc cv experiment=planar2_train cv.folds=5",
        "  gpmpc tabulate",
        "",
        f"`gpmpc <stage> --cfg job` prints the composed config; every knob is documented in {conf_dir()}.",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    if args[0] in ("--version", "-V"):
        print(f"gpmpc {version()}")
        return 0
    stage, rest = args[0], args[1:]
    if stage not in STAGES:
        print(f"gpmpc: error: unknown stage '{stage}'\n\n{usage()}", file=sys.stderr)
        return 2
    if stage == "bench":
        target = rest[0] if rest and "=" not in rest[0] and not rest[0].startswith("-") else "solver"
        rest = rest[1:] if rest and rest[0] == target else rest
        if target not in BENCH_TARGETS:
            print(
                f"gpmpc bench: error: unknown benchmark '{target}'; choose one of {list(BENCH_TARGETS)}",
                file=sys.stderr,
            )
            return 2
        rest = [f"bench={target}", *rest]
    from gpmpc.stages.command_line import check_command_line

    try:
        check_command_line(rest)
    except ConfigError as err:
        print(f"gpmpc {stage}: error: {err}", file=sys.stderr)
        return 2
    sys.argv = [f"gpmpc {stage}", *rest]
    sweep = any(a in ("-m", "--multirun") for a in rest)
    # errors reach us instead of Hydra's printer (exit 1 for all): a failed sweep job's, and a config Hydra cannot
    # load (a --config-dir file that is no YAML), which the command-line check above steps aside for
    os.environ.setdefault("HYDRA_FULL_ERROR", "1")
    try:
        with workers_stop_with_us(f"gpmpc {stage}", SWEEP_STOP_GRACE_S) if sweep else nullcontext():
            importlib.import_module(f"pipeline.{stage}").main()
    except Exception as err:
        from pipeline._entry import StageFailed

        if _unreadable_config(err) and not getattr(err, "raised_in_stage", False):
            print(f"gpmpc {stage}: error: the config does not load: {_first_lines(err)}", file=sys.stderr)
            print(
                "  fix: correct that YAML file or override (`gpmpc <stage> --cfg job` prints what composes)",
                file=sys.stderr,
            )
            return 2
        if not (sweep and isinstance(err, StageFailed)):
            raise
        # its message was printed by the job; the launcher ran the other jobs of its batch first
        print(
            f"gpmpc {stage}: error: a job of the sweep failed (exit {err.code}, message above); every job's status "
            "is in the sweep folder's index.jsonl (`gpmpc aggregate` lists the failed ones)",
            file=sys.stderr,
        )
        return err.code
    return 0


def _unreadable_config(err: BaseException) -> bool:
    """A YAML or Hydra composition error of the config files (not of a stage: those are handled by run_stage)."""
    import yaml
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    chain = [err, err.__cause__, err.__context__]
    return any(isinstance(e, yaml.YAMLError | HydraException | OmegaConfBaseException) for e in chain if e)


def _first_lines(err: BaseException) -> str:
    cause = next((e for e in (err.__cause__, err.__context__) if e is not None), None)
    text = " ".join(str(e).strip() for e in (err, cause) if e is not None and str(e).strip())
    return " ".join(text.split())[:600]


if __name__ == "__main__":
    sys.exit(main())
