"""GridResponder grid layer."""
