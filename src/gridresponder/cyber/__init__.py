"""GridResponder cyber layer."""
