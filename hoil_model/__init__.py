"""hoil_model: the HOIL 3D human pose model (PTv3 + CPPool + keypoint decoder), trained on hoilgen shards."""

__version__ = "0.1.0"
