"""safeinit: learning safe initial states for teams of Dubins vehicles.

The package holds the science (value grid, controller, simulator, learning, evaluation); the
Snakemake workflow in ``workflow/`` only wires files together.
"""

__version__ = "0.1.0"

from ._torch_env import pin_kernels as _pin_kernels

_pin_kernels()  # before any module imports torch: same kernels, same bits on every machine
