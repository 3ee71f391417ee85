"""Figures and report tables (``figures``, ``showcase``, ``tables``).

Imports: ``core`` ... ``studies``.
"""
