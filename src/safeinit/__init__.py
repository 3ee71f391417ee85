"""safeinit: learning safe initial states for teams of Dubins vehicles.

The package holds the science (value grid, controller, simulator, learning, evaluation); the
Snakemake workflow in ``workflow/`` only wires files together.
"""

__version__ = "0.1.0"
