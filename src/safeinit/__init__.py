"""safeinit: learning safe initial states for teams of Dubins vehicles.

The package holds the science (value grid, controller, simulator, learning, evaluation); the
Snakemake workflow in ``workflow/`` only wires files together.
"""

__version__ = "0.1.0"

from safeinit.core.portable import pin_kernels as _pin_kernels

_pin_kernels()  # before any module imports torch: same kernels, same bits on every machine

from safeinit.core.codedeps import use_numba_cache_dir as _use_numba_cache_dir

# before any module defines a cached numba function: the kernels' cache folder is named by the hash
# of every kernel module's source, so an edit of a callee in another file is never served stale
_use_numba_cache_dir()
