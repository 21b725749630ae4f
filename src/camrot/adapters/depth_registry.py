"""Import this module to register camrot's depth pipeline steps in every importable mm registry.

For configs: ``custom_imports = dict(imports=["camrot.adapters.depth_registry"])``. It calls
:func:`camrot.adapters.depth.register` once; its errors surface.
"""
from __future__ import annotations

from .depth import register

#: The registries the steps were added to ("module.NAME").
REGISTERED = register()
