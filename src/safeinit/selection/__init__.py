"""Choosing a start set among candidates: the choice rules (``choice``), the configured selectors
and their training (``selectors``, ``scene_training``) and the online API (``online_api``).

Imports: ``core``, ``reach``, ``sim``, ``datasets``, ``features``, ``models``, ``tracking``.
"""
