"""Command-line programs for users (``choose``: pick a start set with a trained selector).

Imports: any subpackage.
"""
