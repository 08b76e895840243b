"""Modes (eq. (4)): the mode space, and the graph of allowed switches with their guards
(built whole or lazily).
"""
