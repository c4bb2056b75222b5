"""Accuracy of SLAM and odometry: ATE against ground truth, the Kümmerle et al. relation metric,
and a scripted drive of the fake bot through a world (pure modules; `cli` is the adapter)."""
