# `gpmpc cv`: K-fold cross-validation of the GP methods on one experiment's collect log (thesis Fig. 6.14, 6.31).
# Folds are CONTIGUOUS TIME BLOCKS of the log, not random subsets: neighbouring samples (10 ms apart) are strongly
# correlated, so a random split puts near-copies of every test sample in the training set and the CV error leaks
# towards the training error. Each block is held out once; the GP is trained on the remaining blocks.
# Each method's training settings are the full gp/<method>.yaml config, e.g. `cv.methods.svgp.iterations=4000`.
defaults:
  - /gp@methods.fitc: fitc
  - /gp@methods.vfe: vfe
  - /gp@methods.svgp: svgp
  - _self_

folds: 5                    # K, number of contiguous time-block folds (>= 2)
studies: [methods, inducing]  # which studies to run: methods (Fig. 6.31) and/or inducing (Fig. 6.14)
compare: [fitc, vfe, svgp]  # methods of the comparison study (keys of cv.methods)
sweep_method: vfe           # method of the M~ sweep (a key of cv.methods)
sweep_num_inducing: [5, 10, 15, 20, 25, 30, 40, 60]  # M~ values of the sweep
methods:
  svgp:
    # compare the methods by their own objectives (thesis §6.1.2); gp=svgp's default for the MPC is exact_ml
    hyperparameters: elbo
# outputs: ${paths.results_dir}/<experiment>/cv_<study>.csv (mean ± std per output), cv_<study>_folds.csv (per fold)
# and ${paths.results_dir}/figures/cv_<study>_<experiment>.png
