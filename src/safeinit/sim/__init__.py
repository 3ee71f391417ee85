"""Simulation: scenarios and candidate start sets (``scenarios``), the integer program that decides
who avoids whom (``assignment``), the safety-aware controller (``controller``) and the vectorised
simulator (``simulator``).

Imports: ``core``, ``reach``.
"""
