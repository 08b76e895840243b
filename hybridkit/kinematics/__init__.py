"""The kinematics of one mode: eq. (2)'s active rows, one or many candidates at once, and
the geometry of the robot's body and its support polygon.
"""
