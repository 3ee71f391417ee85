"""Foundations every stage uses: atomic file I/O and checksums (``io``), seeds from the config seed
(``seeding``), the typed stage specs (``specs``), the pinned numerical kernels (``portable``) and
the import-graph code hashes and numba cache folder (``codedeps``).

Imports: no other safeinit subpackage.
"""
