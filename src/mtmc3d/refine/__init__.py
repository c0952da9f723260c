"""Offline refinement of a finished online run (``mtmc3d refine``, ``track --offline``)."""
