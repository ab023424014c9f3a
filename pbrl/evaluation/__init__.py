"""Evaluation: the paper's K+1 prioritisation tables and promptability score (``table``, ``evaluate``:
``pbrl eval``), batched evaluation episodes under a fixed ``w`` (``rollout``), weight sweeps, Pareto
fronts and trajectory maps (``plots``), and the house tour of ``pbrl demo`` (``house_tour``)."""
