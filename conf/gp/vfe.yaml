# VFE sparse GP (Titsias 2009 collapsed bound; eqs. 4.26-4.29), one GP per output, all outputs batched in torch float64.
# Kernel hyperparameters AND inducing inputs maximise the collapsed ELBO (q(u) at its analytic optimum, 4.29).
method: vfe 
num_inducing: 20        # M~, number of inducing points per output
optimizer: lbfgs        # lbfgs (strong-Wolfe line search, stops by the rules below) | adam (thesis-style, exactly
                        # `iterations` steps; use ~2000+ iterations and learning_rate ~0.01-0.05)
iterations: 1000        # CAP on L-BFGS iterations (a safety net; the run normally ends by `tolerance`)
learning_rate: 1.0      # L-BFGS initial step (use ~0.05 with adam)
# L-BFGS stopping rules (gpmpc/gp/optimise.py), on the summed objective f (log marginal likelihood / bound, nats):
#   tolerance: stop when the mean relative gain per iteration over the last `tolerance_window` iterations is
#     <= tolerance, i.e. |f_k - f_(k-w)| <= w * tolerance * max(1, |f_k|). The joint problem (hyperparameters +
#     M x D inducing coordinates per output) has no sharp optimum: on the real UR10e log (N 2700, D 18, P 6,
#     M~ 20) the bound keeps creeping up for thousands of iterations (~21 180 nat at 500, 21 400 at 1000, 21 495
#     at 2500 iterations; Adam-40 000: 21 575, measured). 3e-5 (~0.6 nat per iteration there) stops it after 513
#     iterations, 9.1 s for all outputs on one core (1e-5: 882 iterations), planar2_train after 67 (0.4 s). The
#     longer run did not lower the 5-fold CV RMSE there: each of the two was lower on 3 of the 6 outputs. The
#     window (20) keeps one short line-search step from ending a run that is still moving.
#   grad_tolerance: stop when max |d(-f/N)/d theta| <= grad_tolerance (per-sample loss gradient; 0 = off).
tolerance: 3.0e-5
tolerance_window: 20
grad_tolerance: 1.0e-6
history_size: 50        # L-BFGS curvature pairs. Each costs two vector ops per iteration: with 100 pairs they were
                        # ~20 % of the training time on the UR10e set, which took more iterations than 50 (552 vs 513)
batch_size: 128         # unused (full-batch objective)
noise_std_floor: 1.0e-4 # lower bound on the noise std sigma_n (original target units)
jitter: 1.0e-6          # added to K_uu, relative to the signal variance
init_inducing: kmeans   # kmeans | random (seeded subset of the training inputs)
warm_start_steps: 0     # full-batch Adam steps (size warm_start_learning_rate) before L-BFGS starts (0 = none).
                        # On ur10e_joint, 300 steps raised the bound from 21 173 to 21 241 nat (Adam-40 000: 21 575)
                        # and moved the 3-seed 5-fold CV RMSE by -18 % (output 6) to +12 % (output 5), at ~2x the
                        # training time (measured), so it is not the default
warm_start_learning_rate: 0.05
restarts: 1             # fits from init_inducing and restarts-1 more seeded random subsets (seed+1, ...); per output the
                        # one with the highest objective is kept (costs restarts x the training time)
log_every: 5            # record the training curve (objective, training RMSE, hyperparameters) every this many
                        # iterations (and at the stop); the RMSE needs an extra pass, so not every iteration
num_threads: 1          # torch intra-op threads (null = all cores). 1: on a shared 2-core machine 2 threads ran 26x slower (spinning)
device: cpu             # torch device (cpu; cuda only where available)
