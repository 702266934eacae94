# Exact GP regression, type-II maximum likelihood (eqs. 4.19-4.21), one GP per output, torch float64.
method: exact
num_inducing: 0         # unused by the exact GP
iterations: 200         # optimiser steps (L-BFGS)
learning_rate: 0.1
batch_size: 0           # full batch
noise_std_floor: 1.0e-4
init_inducing: kmeans   # unused
log_every: 5
device: cpu
