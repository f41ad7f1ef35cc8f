"""hoilgen: synthetic human-object-interaction LiDAR data.

Data flow: sources -> Frame -> body model -> scene -> contact -> sensor rays -> ray casting
-> noise -> labels -> Zarr shards. This package never imports torch or ``hoil_model``.
"""

__version__ = "0.1.0"
