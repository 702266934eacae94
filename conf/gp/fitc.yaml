# FITC sparse GP (Snelson & Ghahramani 2005; eqs. 4.23-4.24), one GP per output, all outputs batched in torch float64.
# Kernel hyperparameters AND inducing inputs maximise the FITC log marginal likelihood (collapsed: no q(u) parameters).
method: fitc
num_inducing: 20        # M~, number of inducing points per output
optimizer: lbfgs        # lbfgs (see lbfgs_outputs; stops by the rules below) | adam (thesis-style, exactly
                        # `iterations` steps; use ~2000+ iterations and learning_rate ~0.01-0.05)
iterations: 500         # CAP on L-BFGS iterations (FITC costs ~2x VFE per iteration and creeps on longer than
                        # VFE: at 1000 it still had not met `tolerance` on the UR10e-sized set, 48 s)
learning_rate: 1.0      # L-BFGS initial step (use ~0.05 with adam)
lbfgs_outputs: separate # separate: one L-BFGS per output, batched | summed: one L-BFGS on the summed objective (see
                        # conf/gp/vfe.yaml). Measured (seed 0, same session): planar2_train 4 247.6 nat in 1.7 s, 211
                        # iterations (summed: 4 240.8 nat in 3.4 s, 221); UR10e log 26 249 nat in 12.6 s, 3 outputs at
                        # the 500 cap (summed: 26 027 nat in 17.3 s at the cap; separate higher on 5 of the 6 outputs)
# L-BFGS stopping rules, per output with `separate`, on the sum with `summed` (as in conf/gp/vfe.yaml):
#   tolerance: stop when the mean relative gain per iteration over the last `tolerance_window` iterations is
#     <= tolerance (relative to max(N, |f|) per output with separate, max(1, |f|) summed). float64 itself resolves
#     ~1e-16, but the joint problem (hyperparameters + M x D inducing coordinates per output) keeps creeping up
#     for thousands of iterations; 2e-5 with a window of 20 stops planar2_train after ~210-225 iterations.
#   grad_tolerance: stop when max |d(-f/N)/d theta| <= grad_tolerance (per-sample loss gradient; 0 = off).
tolerance: 2.0e-5
tolerance_window: 20
grad_tolerance: 1.0e-6
history_size: 100       # L-BFGS curvature pairs (20 -> 100: ~25% fewer iterations to the same bound here)
batch_size: 128         # unused (full-batch objective)
noise_std_floor: 1.0e-4 # lower bound on the noise std sigma_n (original target units)
jitter: 1.0e-6          # added to K_uu's diagonal, relative to the signal variance, in training, predict() and the CasADi
                        # export alike; where K_uu + jitter sf2 I still does not factorise, more is added (x10 steps from
                        # 1e-10 of its mean diagonal, gpmpc/gp/linalg.py), deterministically, so all three use the same
                        # matrix. The trained artifact records per output the jitter used, the effective rank of the
                        # inducing set and the bound as optimised and jitter-free (metadata.conditioning;
                        # gpmpc/gp/conditioning.py). This jitter is a regulariser: on ur10e_joint (`gpmpc bench gp`,
                        # 2-core machine) 1e-6 gave a jitter-free bound of 20 997 nat, 1e-10 21 138 nat, a fit with
                        # 1e-10 run to full convergence more on every output. 1e-6 stays the default for the reason
                        # measured in conf/gp/vfe.yaml (the exported variance cannot match predict() to 1e-9 at 1e-10)
reinit_rounds: 0        # after L-BFGS, rounds that replace the redundant inducing inputs (conditional variance given
                        # the others <= reinit_tolerance sf2: beyond the effective rank) by the training inputs of
                        # largest conditional variance and train those outputs on (fresh memory, each round up to
                        # `iterations`); an output keeps a round only if its objective rose (gpmpc/gp/collapsed_train.py;
                        # needs lbfgs + separate). 0 = off (issue 24; measured in the note, not yet the default)
reinit_tolerance: 1.0e-6 # conditional variance (relative to sf2) at or below which an inducing input is redundant
init_inducing: kmeans   # kmeans | random (seeded subset of the training inputs) | greedy (training inputs of largest
                        # conditional variance one after another, at the initial lengthscale; deterministic)
warm_start_steps: 0     # full-batch Adam steps (size warm_start_learning_rate) before L-BFGS starts (0 = none).
                        # (see conf/gp/vfe.yaml for what it did on the UR10e data)
warm_start_learning_rate: 0.05
lengthscale_prior_std: 2.0     # type-II MAP with a log-normal lengthscale prior as in gp/vfe.yaml (null = maximum
                               # likelihood). Measured (1 seed, 5-fold time-block CV, 2-core machine), CV RMSE vs the
                               # Adam-40 000 baseline per output: ur10e_joint -23/+17/+10/+1.1/-27/+0.7 % without the
                               # prior, -23/+11/-12/-2.6/-23/+2.8 % with it (13.4 s vs 14.1 s training); planar2_train
                               # -6.1/+0.4 % without, -1.0/-3.7 % with
lengthscale_prior_median: 3.0  # median of that prior (standardised input units; = the initial lengthscale)
restarts: 1             # fits from init_inducing and restarts-1 more seeded random subsets (seed+1, ...); per output the
                        # one with the highest objective is kept (costs restarts x the training time)
log_every: 5            # record the training curve (objective, training RMSE, hyperparameters) every this many
                        # iterations (and at the stop); the RMSE needs an extra pass, so not every iteration
num_threads: 1          # torch intra-op threads (null = all cores). 1: on a shared 2-core machine 2 threads ran 26x slower (spinning)
device: cpu             # torch device (cpu; cuda only where available)
