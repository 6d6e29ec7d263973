"""Pedestrian posture by inverse kinematics to the posture table (procedure section 3).

Package data: ``data/postures.csv``, the posture table (THUMS postures 1-11, GHBMC postures 1-3).
"""

__all__: list[str] = []
