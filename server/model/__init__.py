"""Pure: missions, alerts, the trace correction (numpy and dataclasses; no LCM, web stack or
wall clock).
"""
