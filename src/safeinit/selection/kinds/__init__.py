"""One module per learned selector, each with ``KINDS``: the
:class:`~safeinit.selection.registry.SelectorKind` entries it registers. The registry finds them
by listing this folder (``safeinit.core.codedeps`` counts every module here as a dependency of
the registry); a new module here plus its name in ``selectors.learned`` adds a selector.
"""

#: read by safeinit.core.codedeps: the registry imports every module of this folder by name
DISCOVERS_ITS_MODULES = True
