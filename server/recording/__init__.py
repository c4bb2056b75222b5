"""Recordings: the server's recorder, the dashboard's replay and its index, SLAM re-runs on
recordings, and other logs converted into LCM logs.
"""
