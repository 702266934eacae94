"""Gaussian-process models of the residual dynamics (thesis sections 4.2-4.4), own torch code.

Public API: GPDataset, residual_dataset, GPModel, ExactGP, FITC, VFE, SVGP, fit_gp, TrainingHistory, load_gp.
"""

from gpmpc.gp.artifact import load_gp, save_gp
from gpmpc.gp.base import GPModel, PredictiveTerms
from gpmpc.gp.collapsed import FITC, VFE
from gpmpc.gp.dataset import GPDataset, Standardisation, residual_dataset
from gpmpc.gp.exact import ExactGP
from gpmpc.gp.svgp import SVGP
from gpmpc.gp.training import TrainingHistory, fit_gp

__all__ = [
    "GPDataset",
    "GPModel",
    "ExactGP",
    "FITC",
    "VFE",
    "SVGP",
    "PredictiveTerms",
    "Standardisation",
    "TrainingHistory",
    "fit_gp",
    "load_gp",
    "residual_dataset",
    "save_gp",
]
