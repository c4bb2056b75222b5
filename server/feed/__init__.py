"""State -> frames -> clients: the broadcast, the views (live or a replay), the hub of the
clients' outboxes, the 3D view.
"""
