"""The worker nodes' processes: the supervisor and the node presets."""
