"""GridResponder agents layer."""
