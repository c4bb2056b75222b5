"""Everything that commands the robot: the one publisher (`commands`), goals and missions
(`mission_control`, `mission_store`), the control gate.
"""
