"""Interactive browser viewer of rangeloc's loci (``rangeloc view MAP``).

Layering: this package imports the core (:mod:`rangeloc.solver`,
:mod:`rangeloc.workspace`, ...) and FastAPI; the core never imports it.
"""

from .app import Limits, create_app

__all__ = ["Limits", "create_app"]
