"""pbrl.serve – the web interface where a person teaches the robot their preferences.

:func:`create_app` builds the FastAPI app from a serve config (a plain mapping, as
``pbrl/configs/serve.yaml`` composes it); the ``pbrl serve`` command (:mod:`pbrl.commands.serve`)
runs it with uvicorn. See docs/web_interface.md.
"""

from pbrl.serve.app import check_serve_config, create_app

__all__ = ["check_serve_config", "create_app"]
