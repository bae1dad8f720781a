"""TDMA slot assignment: a colouring in which no two transmitters that would collide at a
receiver needing their messages share a slot.

Two transmitters within two hops of each other could collide at a common neighbour, so
slots are a proper colouring of the *square* of the radio graph restricted to the nodes
that transmit in the phase (greedy, largest degree first, ties by id: deterministic).

``receivers`` narrows which nodes count as receivers: a collision at a node that will never
use the message (an iteration-phase StateRefresh at a UAV that has stopped or never
iterates) loses nothing, so two transmitters conflict only if they are radio neighbours and
one of them is a receiver (half duplex), or share a neighbour that is a receiver. ``None``
(the default) counts every node, as LTI's Init_cmds and the sync convergecast need.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping

import networkx as nx


def two_hop_conflicts(active: Iterable[int], neighbours: Mapping[int, set[int]],
                      receivers: Collection[int] | None = None) -> nx.Graph:
    """Conflict graph among ``active`` nodes: an edge if they could collide at a receiver
    (within two hops; with ``receivers``, only through receivers -- see the module doc)."""
    act = sorted(set(active))
    g = nx.Graph()
    g.add_nodes_from(act)
    aset = set(act)
    hears = (lambda n: True) if receivers is None else set(receivers).__contains__
    for a in act:
        near = set(neighbours.get(a, set()))
        reach = {b for b in near if hears(a) or hears(b)}
        for c in near:
            if hears(c):
                reach |= neighbours.get(c, set())
        for b in reach & aset:
            if b > a:
                g.add_edge(a, b)
    return g


def assign_slots(active: Iterable[int], neighbours: Mapping[int, set[int]],
                 receivers: Collection[int] | None = None) -> dict[int, int]:
    """Slot index per active node (0-based); deterministic."""
    g = two_hop_conflicts(active, neighbours, receivers)
    slots: dict[int, int] = {}
    for n in sorted(g.nodes, key=lambda n: (-g.degree(n), n)):
        used = {slots[m] for m in g.neighbors(n) if m in slots}
        s = 0
        while s in used:
            s += 1
        slots[n] = s
    return slots
