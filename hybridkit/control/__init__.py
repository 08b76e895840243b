"""The control law: eq. (5)'s pseudo-inverse controller, the reference of eqs. (6)-(7),
mode transitions (eq. (14)) and the controller across switches.
"""
