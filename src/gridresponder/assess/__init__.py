"""GridResponder assess layer."""
