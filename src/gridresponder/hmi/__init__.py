"""The operator HMI: a FastAPI + Jinja2 web app over the event store.

Build it with :func:`create_app` (no import-time settings); serve it with uvicorn
(``gridresponder hmi``).
"""

from gridresponder.hmi.app import create_app

__all__ = ["create_app"]
