# Exact GP regression, type-II maximum likelihood (eqs. 4.19-4.21), one GP per output, torch float64.
method: exact
num_inducing: 0         # unused by the exact GP
iterations: 200         # optimiser steps (L-BFGS)
learning_rate: 1.0       # L-BFGS initial step
batch_size: 128         # unused by the exact GP (full batch)
noise_std_floor: 1.0e-4
init_inducing: kmeans   # unused
log_every: 5
device: cpu
