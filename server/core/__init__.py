"""What every room may use: the settings, access control, the data directory, service errors."""
