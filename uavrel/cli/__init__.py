"""The ``uavrel`` command line, one module per command group (:mod:`uavrel.cli.app` mounts them)."""

from uavrel.cli.app import app, main

__all__ = ["app", "main"]
