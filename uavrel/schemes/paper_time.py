"""The 2023 paper's time accounting (section V-C), computed from a run's phase records.

The project's clock (:mod:`uavrel.schemes.schedule`, ``time.accounting: physical``) charges a
phase its transmitters' two-hop TDMA colouring and skips stopped nodes. The paper's accounting
(``time.accounting: paper``) charges, with d one local solve and s one state message's air time:

* parallel: each phase d + Δ·s, Δ the largest degree of the radio graph among the phase's
  active nodes (a parallel phase's active nodes are all the running ones);
* RIPPLE: each phase d + Δ_L·s, Δ_L the largest number of same-layer radio neighbours among
  the phase's active nodes (2(P-1) + h phases, as the physical clock counts them);
* sequential: N·(d + s) per round, N the nodes that iterate: every one of them is charged in
  every round, also after it stopped (a stopped node is charged its own last phase).

Per phase, d is the charged compute the physical clock uses (the slowest active node's solve
plus the slowest receiver's processing, ``compute_ms + recv_ms``), s is one slot of the phase's
largest message (:func:`~uavrel.schemes.schedule.slot_length_ms`: air time at the network's
bitrate plus the guard), and a phase in which a node transmitted also pays one latency, as on
the physical clock. So the two clocks differ only in the slots they charge, and for sequential
in its stopped nodes. Phases the paper does not have (the sync cycles of ``estimation.coarse``
and ``estimation.stop: global``) are charged as the physical clock charges them, and LTI phases
are not iteration phases. Centralized runs have no iteration phases; their iteration time is
the central solve under both accountings.

Everything here reads the ``phase`` trace records both executors write (``active`` the list of
active ids, ``compute_ms``, ``recv_ms``, ``max_bytes``, ``n_sent``, ``slots``, ``max_degree``,
``max_layer_degree``, ``slot_ms``, ``latency_ms``), so ``uavrel sim`` and ``uavrel swarm up``
give the same figure, and like :func:`~uavrel.schemes.schedule.retime_ms` it can re-time a run on
another radio or computer.
"""

from __future__ import annotations

from collections.abc import Iterable

from uavrel.scenario import NetworkConfig
from uavrel.schemes.schedule import LTI_KINDS, slot_length_ms

ITERATE = "iterate"


def _solve_ms(p: dict, compute_factor: float) -> float:
    return compute_factor * (p["compute_ms"] + p["recv_ms"])


def _paper_air_ms(p: dict, n_slots: int, net: NetworkConfig | None) -> float:
    """``n_slots`` slots of the phase's largest message plus one latency (nothing if nobody sent);
    on ``net``, or on the radio the run had (the phase's ``slot_ms`` and ``latency_ms``)."""
    if not p["n_sent"]:
        return 0.0
    if net is None:
        return n_slots * p["slot_ms"] + p["latency_ms"]
    return n_slots * slot_length_ms(p["max_bytes"], net) + net.latency_ms


def _physical_ms(p: dict, net: NetworkConfig | None, compute_factor: float) -> float:
    """The phase as the physical clock charges it (its TDMA slots)."""
    return _solve_ms(p, compute_factor) + _paper_air_ms(p, p["slots"], net)


#: The schemes the paper's accounting is defined for.
PAPER_SCHEMES = ("sequential", "parallel", "ripple")


def phase_charges(phases: Iterable[dict], scheme: str, net: NetworkConfig | None = None,
                  compute_factor: float = 1.0) -> dict[int, float]:
    """The paper's charge (ms) of each iteration phase, by phase index (LTI phases left out), on
    the run's own radio and computer, or re-timed on ``net`` with compute ``compute_factor`` times
    as costly (as :func:`~uavrel.schemes.schedule.retime_ms`).

    Sequential: a round is a pass over the running nodes in id order (a new one begins where the
    active id does not grow); the nodes of N that a round skips, having stopped, are charged at
    the round's last phase.
    """
    if scheme not in PAPER_SCHEMES:
        raise ValueError(f"no paper accounting for scheme {scheme!r}")
    its = sorted((p for p in phases if p.get("ev", "phase") == "phase" and p["kind"] not in LTI_KINDS),
                 key=lambda p: p["phase"])
    out: dict[int, float] = {}
    seq: list[dict] = []
    for p in its:
        if p["kind"] != ITERATE:            # a sync phase: not the paper's; the physical charge
            out[p["phase"]] = _physical_ms(p, net, compute_factor)
        elif scheme == "sequential":
            seq.append(p)
        else:
            delta = p["max_degree"] if scheme == "parallel" else p["max_layer_degree"]
            out[p["phase"]] = _solve_ms(p, compute_factor) + _paper_air_ms(p, delta, net)
    if seq:
        out.update(_sequential_charges(seq, net, compute_factor))
    return out


def _sequential_charges(seq: list[dict], net: NetworkConfig | None, compute_factor: float) -> dict[int, float]:
    """N·(d + s) per round: each node's own phase, and for a node the round skips, its last one
    (before it ran at all, its first)."""
    rounds: list[list[dict]] = []
    prev = None
    for p in seq:
        (uav,) = p["active"]
        if prev is None or uav <= prev:
            rounds.append([])
        rounds[-1].append(p)
        prev = uav
    own = {p["phase"]: _solve_ms(p, compute_factor) + _paper_air_ms(p, 1, net) for p in seq}
    first: dict[int, float] = {}
    for p in seq:
        first.setdefault(p["active"][0], own[p["phase"]])
    last = dict(first)
    out: dict[int, float] = {}
    for rnd in rounds:
        ran = set()
        for p in rnd:
            out[p["phase"]] = own[p["phase"]]
            last[p["active"][0]] = own[p["phase"]]
            ran.add(p["active"][0])
        out[rnd[-1]["phase"]] += sum(c for uav, c in last.items() if uav not in ran)
    return out


def paper_iteration_ms(phases: Iterable[dict], scheme: str, net: NetworkConfig | None = None,
                       compute_factor: float = 1.0) -> float:
    """The paper's iteration time (ms, from the end of LTI) of a run's phase records."""
    return sum(phase_charges(phases, scheme, net, compute_factor).values())


def paper_clock(phases: Iterable[dict], scheme: str, net: NetworkConfig | None = None) -> dict[int, float]:
    """The paper's iteration time at the end of each iteration phase (ms from the end of LTI)."""
    t, out = 0.0, {}
    for ph, c in sorted(phase_charges(phases, scheme, net).items()):
        t += c
        out[ph] = t
    return out
