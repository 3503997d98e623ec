"""GridResponder fusion layer."""
