"""Experiments that use camrot's public API (not part of the installed package)."""
