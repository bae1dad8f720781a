"""TDMA slot assignment: a colouring in which no two nodes within two hops share a slot.

Two transmitters within two hops of each other could collide at a common neighbour, so
slots are a proper colouring of the *square* of the radio graph restricted to the nodes
that transmit in the phase (greedy, largest degree first, ties by id: deterministic).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import networkx as nx


def two_hop_conflicts(active: Iterable[int], neighbours: Mapping[int, set[int]]) -> nx.Graph:
    """Conflict graph among ``active`` nodes: an edge if they are within two hops."""
    act = sorted(set(active))
    g = nx.Graph()
    g.add_nodes_from(act)
    aset = set(act)
    for a in act:
        reach = set(neighbours.get(a, set()))
        for b in list(reach):
            reach |= neighbours.get(b, set())
        for b in reach & aset:
            if b > a:
                g.add_edge(a, b)
    return g


def assign_slots(active: Iterable[int], neighbours: Mapping[int, set[int]]) -> dict[int, int]:
    """Slot index per active node (0-based); deterministic."""
    g = two_hop_conflicts(active, neighbours)
    slots: dict[int, int] = {}
    for n in sorted(g.nodes, key=lambda n: (-g.degree(n), n)):
        used = {slots[m] for m in g.neighbors(n) if m in slots}
        s = 0
        while s in used:
            s += 1
        slots[n] = s
    return slots
