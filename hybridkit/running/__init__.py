"""Running a hybrid system: the one hybrid loop, simulation, the real-time loop, its pose
and parameter sources and its stop signals.
"""
