"""The workbench's procedures (step tests, UMBmark, gyro) as jobs: one at a time, each on a
thread of its own, off the event loop.
"""
