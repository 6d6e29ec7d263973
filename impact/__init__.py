"""Generic vehicle against the positioned pedestrian: head contact time, trajectories, contact forces.

Procedure sections 4 to 6. Package data: ``data/gv_profiles.toml``, the representative GV midsection profiles.
"""

__all__: list[str] = []
