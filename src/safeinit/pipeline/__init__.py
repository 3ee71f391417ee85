"""The workflow's own machinery: the config and its schema (``config``, ``config_doc``), checks of
the artefacts on disk (``verify``), the reproduction check (``reproduce``) and compiling the kernels
before the first job (``compile_kernels``).

Imports: any subpackage but ``cli``.
"""
