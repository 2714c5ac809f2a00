"""Constitutive law: fit, error estimates, exports for forming codes."""
from .fit import Law, LawError, fit, fit_all

__all__ = ["Law", "LawError", "fit", "fit_all"]
