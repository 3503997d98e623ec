"""GridResponder cli layer."""
