"""GridResponder hmi layer."""
