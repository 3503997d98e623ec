"""GridResponder rid layer."""
