"""Sweeps: designs of experiments over the micro model, stored as result cubes.

``Design`` reads a design file; ``run(design, output)`` runs (or resumes) it locally
or on a dask cluster and returns the cube as an ``xarray.Dataset``.
"""
from .design import Design, DesignError
from .runner import SweepError, run

__all__ = ["Design", "DesignError", "SweepError", "run"]
