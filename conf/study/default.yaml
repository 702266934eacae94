# `gpmpc study` (issue 21): how often GP-MPC beats linear MPC on random held-out references (gpmpc/stages/study.py).
# It reads the evaluation log of every (system, controller, variant, reference seed) below, written by `make study`
# (`gpmpc evaluate -m experiment=study_* controller=... trajectory.seed=range(K) 'paths.variant=_r${trajectory.seed}'`),
# and writes <out>/runs.csv (one row per expected run, status ok | missing | unreadable | mismatch), missing.csv,
# summary.csv (one row per system, controller and variant) and the figures study_ratio_box.png, study_ratio_cdf.png.
# System label -> its study experiment (conf/experiment/study_*.yaml); add one with +study.systems.<label>=<experiment>.
systems:
  planar2: study_planar2
  ur10e_joint: study_ur10e_joint
  ur10e_task: study_ur10e_task
  space_joint: study_space_joint
include: null          # the system labels to read (e.g. [planar2]); null: every system above
controllers: [linear_mpc, gp_mpc, nmpc]  # controllers read for every system (their logs <controller><suffix>.mcap)
baseline: linear_mpc   # every ratio is per reference against this controller on the same reference (one of controllers)
n_references: 20       # K: the reference seeds first_seed .. first_seed + K - 1 (`make study STUDY_K=...`)
first_seed: 0          # first reference seed (trajectory.seed)
# Variant label -> the file-stem suffix of its runs, `{seed}` standing for the reference seed: the suffix the sweep
# gave through paths.variant. `thesis`: GP-MPC with the GP trained on the training experiment's single trajectory.
# `multi`: GP-MPC with the GP trained on the training trajectory plus STUDY_X random excitation references
# (`make study`: data/<experiment>/gp_<method>_multi.npz from `gpmpc train train_collect_variants=[...]`; UR10e joint
# space and planar arm, see variant_scope). `online`: the thesis GP plus the online sliding dictionary of the last
# measured residuals (controller.mpc.online={size: 20, stride: 1}, gpmpc/control/online_gp.py); `multi_online`: the
# multi GP plus the same dictionary (online: every system; multi_online where the multi GP exists).
variants:
  thesis: _r{seed}
  multi: _multi_r{seed}
  online: _online_r{seed}
  multi_online: _multi_online_r{seed}
# Variant label -> the systems and controllers it is run for (a key left out: all of them; a label left out: every
# system and controller). The GP variants only change GP-MPC, and only these systems have their runs so far.
variant_scope:
  multi: {systems: [ur10e_joint, planar2], controllers: [gp_mpc]}
  online: {controllers: [gp_mpc]}
  multi_online: {systems: [ur10e_joint, planar2], controllers: [gp_mpc]}
# The variant whose baseline runs the ratios are taken against (null: the baseline of the same variant): every
# variant is compared with the same linear MPC runs of the thesis variant.
baseline_variant: thesis
# Variants made with nothing but experiment, controller, trajectory.seed and paths.variant (plus the content
# overrides given to this `gpmpc study` call, as for tabulate): each run's recorded config is compared with that
# composition and a run made with other settings (another horizon, weights or duration) is listed as a mismatch, not
# paired (gpmpc/stages/study_configs.py). The other variants carry settings of their own and are not checked.
# null or []: none checked.
config_checked_variants: [thesis]
out: ${paths.results_dir}/study   # writes <out>/runs.csv, summary.csv, missing.csv and the figures
