"""GridResponder cases layer."""
