"""pbrl.serve – the web interface where a person teaches the robot their preferences (``pbrl serve``).

:func:`create_app` builds the FastAPI app from the serve config; :func:`serve` runs it with uvicorn.
See docs/web_interface.md.
"""

from pbrl.serve.app import create_app, serve

__all__ = ["create_app", "serve"]
