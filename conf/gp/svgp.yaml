# Sparse variational GP (Hensman et al. 2013; ELBO 4.30, prediction 4.52), one GP per output, torch float64.
method: svgp
num_inducing: 20        # M~, number of inducing points
# Optimisation steps (minibatch Adam, thesis §6.1.2). Each experiment sets the thesis' count (50 000 planar arm,
# 100 000 UR10e task space, 80 000 space manipulator, 180 000 lab); this default serves quick runs and tests.
iterations: 2000
learning_rate: 0.05     # initial Adam step size (decays geometrically during training, final_lr_fraction)
final_lr_fraction: 0.06 # the Adam step size at the last iteration, relative to learning_rate (1.0 = constant)
# How q(u) is learned: adam (q_mu and q_sqrt in the Adam step with the hyperparameters and inducing inputs, as the
# thesis' GPflow SVGP) | natgrad (natural-gradient steps of size natgrad_step per minibatch, Hensman et al. 2013).
# Measured on planar2_train (5000 steps, ELBO hyperparameters, final_q none): ELBO 4001 (adam) vs 3978 (natgrad),
# held-out RMSE on the planar2_test collect log [0.126, 0.263] vs [0.130, 0.254], 15 s vs 24 s.
q_update: adam
natgrad_step: 0.3       # natgrad only: the step size gamma in (0, 1]
# After the last step: collapsed = set q(u) to its exact ELBO maximiser for the final hyperparameters and inducing
# inputs (closed form, O(N M^2) on the full data) | none = keep the last Adam iterate (see gp.deviations).
final_q: collapsed
batch_size: 128         # minibatch size
noise_std_floor: 1.0e-4 # lower bound on the noise std sigma_n (original target units)
init_inducing: kmeans   # kmeans | random (seeded subset of the training inputs) | greedy (training inputs of largest
                        # conditional variance one after another, at the initial lengthscale; deterministic)
log_every: 50           # record the training curve every this many steps
num_threads: 1          # torch intra-op threads (null = all cores): minibatch-128 ops are too small to gain from
                        # a second thread, and extra threads spin badly when other processes share the cores
device: cpu             # torch device (cpu; cuda only where available)
# How the kernel hyperparameters (lengthscales, signal and noise variance) are chosen:
#   elbo     - learned with the SVGP ELBO together with the inducing inputs (thesis §6.1.2);
#   exact_ml - type-II ML of the exact GP (eqs. 4.20-4.21) on the full data set, then q(u) refitted
#              (collapsed optimum) at the SVGP's learned inducing inputs. Longer, better-extrapolating
#              lengthscales: on planar2_test it cuts GP-MPC's one-step prediction error (see README).
#              The training log/curve (gp_svgp_training.mcap) records the SVGP phase.
hyperparameters: exact_ml
exact_ml_iterations: 200  # L-BFGS iterations of the exact-GP hyperparameter fit
deviations:
  - field: gp.final_q
    file: conf/gp/svgp.yaml
    thesis: "q(u) as the last Adam iterate of GPflow's SVGP (§6.1.2)"
    reason: "the collapsed q(u) is the exact maximiser of the same ELBO for the trained hyperparameters and inducing inputs (closed form: the bound can only rise) and removes the minibatch noise of the last iterate; no run involved"
