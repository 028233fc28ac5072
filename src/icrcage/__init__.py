"""icrcage: a reproducible pipeline for grasp planning by Independent Contact Regions and caging.

Importing the package is cheap: heavy or optional back-ends (numba kernels, Open3D, pymeshlab,
pycuda, MLflow, torch) are imported by the modules that use them, when they are used.
"""

__version__ = "0.1.0"
