"""The `/ws` protocol, typed once (frames and client messages), and the generator of its docs
and JavaScript types.
"""
