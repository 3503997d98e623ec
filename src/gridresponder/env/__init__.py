"""GridResponder env layer."""
