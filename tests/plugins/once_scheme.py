"""A test-only scheme, registered from outside the package: every node iterates once, in id order.

It exists to show that a scheme is added in one place (issue 19): this module and its
registration, named in ``UAVREL_PLUGINS``, and both executors run it.
"""

from __future__ import annotations

from uavrel.schemes.orders import iteration_order


@iteration_order("once", phases_per_round=lambda n: n)
def once(k, running, layers, state):
    order = state.setdefault("order", list(running))      # the nodes running when iteration began
    if k > len(order):
        return None
    i = order[k - 1]
    return ([i] if i in running else []), k == len(order)
