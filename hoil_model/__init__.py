"""hoil_model: the HOIL 3D human pose model (PTv3 + CPPool + keypoint decoder), trained on hoilgen shards.

``load_recipe(path)`` reads a run configuration, ``build_model(recipe)`` makes the network;
``model(batch)`` gives its outputs and ``model.losses(outputs, batch)`` the pre-training terms.
"""

from hoil_model.model import build_model
from hoil_model.recipe import load_recipe

__all__ = ["build_model", "load_recipe"]
__version__ = "0.1.0"
