"""``python -m uavrel.cli``: the same entry point as the ``uavrel`` script."""

from uavrel.cli.app import main

main()
