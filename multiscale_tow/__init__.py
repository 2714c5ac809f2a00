"""multiscale_tow: multiscale mechanics of carbon-fibre tows.

>>> import multiscale_tow as mt
>>> scene = mt.Scene.paper()
>>> scene.tow.packing, scene.tow.symmetry
('square', 'quarter')
"""
from . import packing
from .scene import Scene, SceneError
from .micro.solve import solve

__version__ = "0.1.0"
__all__ = ["Scene", "SceneError", "solve", "__version__"]
