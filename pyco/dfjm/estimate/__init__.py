"""Estimators of the controller's coefficients from the plant's (m, h): fit(X, Y) / predict(X)."""

from .anfis import ANFISPSO
from .annf import ANNF
from .base import Estimator, rmse
from .product import OnProduct
from .weighting import WeightingFunction

__all__ = ["Estimator", "rmse", "WeightingFunction", "ANNF", "ANFISPSO", "OnProduct"]
