"""The benchmark: planners, the single-object and clutter protocols, and the report."""
