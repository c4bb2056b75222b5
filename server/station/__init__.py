"""Bus -> state: the intake, the ground state (the one store), the monitor and its ticker, the
C-space overlay.
"""
