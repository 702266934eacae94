# `gpmpc bench gp`: GP training time and 5-fold time-block CV RMSE of each method with M~ inducing points, against an
# Adam baseline of the same method (thesis §6.1.2 trained with Adam for 40 000+ iterations). Writes <out>.json/.csv.
# Each method's settings are its full gp/<method>.yaml config (e.g. `bench.methods.vfe.tolerance=1e-7`).
target: gp                  # selects the GP benchmark in gpmpc.stages.bench.run
defaults:
  - /gp@methods.vfe: vfe
  - /gp@methods.fitc: fitc
  - /gp@methods.svgp: svgp
  - _self_

# experiment names (their collect logs) and/or ur10e_synthetic. ur10e_joint: the real UR10e collect log (4000
# samples, 18 inputs, 6 outputs), taken down to max_samples (the thesis' set had 2667). ur10e_synthetic (below) was
# the stand-in of that shape before the real log existed; it is no longer benchmarked by default.
datasets: [planar2_train, ur10e_joint]
max_samples: 2700           # collect logs with more samples keep this many, evenly spaced in time (null = all)
compare: [vfe, fitc, svgp]  # methods benchmarked (keys of bench.methods)
num_inducing: 20            # M~ for every method
folds: 5                    # contiguous time-block CV folds (see conf/cv/default.yaml)
# CV is repeated for seeds seed, seed+1, ..., seed+cv_seeds-1 on both sides (k-means start of the inducing inputs,
# SVGP minibatch order) and averaged: on ur10e_joint one VFE fit's CV RMSE on an output moved by up to 57 % between
# seeds 0/1/2 (output 1: 0.047/0.074/0.074, measured), more than L-BFGS and Adam differ. The timed full-data fits
# (train_s, baseline_train_s) use the first seed. 1 = a single seed (a third of the baseline cost).
cv_seeds: 3
# cv_no_worse_within_noise: the mean paired difference (ours - baseline, per fold, averaged over seeds) is at most
# noise_sems standard errors (over the K folds) above zero -- "no worse" up to what K folds can resolve;
# cv_no_worse is the strict comparison of the two means.
noise_sems: 2.0
baseline_iterations: 40000  # Adam iterations of the baseline run of each method (0 = skip the baseline)
baseline_learning_rate: 0.01  # Adam step size of the baseline (constant)
baseline_log_every: 1000    # training-curve points of a baseline fit (only logged steps pay for the diagnostics)
baseline_cv: true           # also cross-validate the baseline (K more baseline fits per method and dataset)
# The baseline is the thesis' training: plain Adam on everything. exact/fitc/vfe: full-batch Adam on the same
# objective; svgp: Adam on hyperparameters, inducing inputs AND q(u) on minibatches of batch_size (128), constant
# step, no closed-form q(u) at the end; fitc/vfe: maximum likelihood, no lengthscale prior.
baseline_overrides:
  svgp: {q_update: adam, final_lr_fraction: 1.0, final_q: none}
  vfe: {lengthscale_prior_std: null}
  fitc: {lengthscale_prior_std: null}
# A 40 000-step baseline with K-fold CV is cv_seeds x K + 1 long fits per (dataset, method). Measured on the 2-core
# machine, one fit per core (two invocations in parallel): vfe ~8.5 min on ur10e_joint and ~5 min on planar2_train,
# svgp ~3 resp. ~2 min, fitc ~21 min on ur10e_joint -- i.e. ~2 h of fits for vfe on ur10e_joint with 3 seeds, ~6 h
# for fitc (measured for issue 3 with bench.cv_seeds=1 in a separate invocation). Each finished fit is stored
# in baseline_cache (null = off) under a hash of the data, the full baseline gp config, the seed and the part, and
# reused by later invocations; baseline_parts restricts which fits THIS invocation runs (null = all; e.g.
# [full, 0, 1] now and [2, 3, 4] in a second, possibly parallel, invocation with the same cache; fold parts run for
# every CV seed). Every invocation writes the records with whatever is complete (baseline_cv_rmse stays null until
# all seeds' K folds are cached).
# Reference fit per method: overrides of its gp config, fitted once on the whole data set (first seed). Its
# jitter-free bound is compared per output with ours (bound_at_least_reference, gpmpc/stages/bench_gp_numerics.py).
# The default is issue 24's reference: the same VFE model trained to full convergence (no relative or gradient
# tolerance, a 5000-iteration cap) with jitter 1e-10. null (or a method left out) = no reference fit.
reference:
  vfe: {jitter: 1.0e-10, tolerance: 0.0, grad_tolerance: 0.0, iterations: 5000}
baseline_cache: ${paths.results_dir}/bench/gp_baseline_cache
baseline_parts: null
baseline_only: false        # true: skip the (fast) main fits and CV, only run/merge baseline parts
methods:
  svgp:
    hyperparameters: elbo   # benchmark the SVGP's own objective
    # 6000 natural-gradient/Adam steps (~20-28 s for all outputs here): with the default 2000 (~10 s) the 5-fold CV
    # RMSE was worse than the Adam-40 000 baseline on some outputs (planar2_train output 2 +2.6 %, measured)
    iterations: 6000
# Documented synthetic stand-in for the UR10e data set until its real collect log exists: N samples of
# z = [q, qd, u] (6 + 6 + 6 = 18 inputs, seeded normal with per-group scales) and 6 smooth nonlinear targets
# d_j = sum_i a_ji sin(w_ji^T z + b_ji) + noise (seeded), i.e. the shape of the thesis' 2667-sample, 18-input set.
synthetic:
  n: 2700
  scales: [1.0, 2.0, 5.0]   # std of the q [rad], qd [rad/s] and u [rad/s^2] inputs
  components: 4             # sine components per output
  noise_std: 0.05           # target noise std
  seed: 0
out: ${paths.results_dir}/bench/gp_training  # writes <out>.json and <out>.csv
