"""GridResponder respond layer."""
