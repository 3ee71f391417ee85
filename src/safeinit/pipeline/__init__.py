"""The workflow's own machinery: the config and its schema (``config``, ``config_doc``), checks of
the artefacts on disk (``verify``), the reproduction check (``reproduce``) and compiling the kernels
before the first job (``compile_kernels``).

Imports: any subpackage but ``cli``.
"""

from safeinit.core.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "ConfigError": "config", "load_config": "config", "run_config": "config",
    "read_config_file": "config", "check_config_files": "config", "validate_config": "config",
    "find_damaged": "verify", "repair": "verify",
    "compare_tables": "reproduce",
})
