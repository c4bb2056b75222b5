"""BotLab ground station: shared command line, LCM bus adapter and channel table."""
