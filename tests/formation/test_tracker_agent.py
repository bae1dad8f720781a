"""The tracker agent's pure core: Init_cmd envelopes of a phase -> one WCKF step -> trace."""

from __future__ import annotations

import numpy as np

from agents.tracker import PhaseRanges, TrackerCore
from uavrel.formation.align import node_errors
from uavrel.formation.ekf import KfConfig
from uavrel.formation.wckf import WckfConfig
from uavrel.graph.measurements import Range
from uavrel.lie import Pose
from uavrel.net.codec import Envelope, decode, encode
from uavrel.schemes.messages import InitCmd
from uavrel.trace import read_trace


def _env(src: int, X: np.ndarray, phase: int, rng, ids, sigma=0.05):
    rs = tuple(Range(ids[src], ids[j], float(np.linalg.norm(X[src] - X[j]) + rng.normal(0, sigma)), sigma)
               for j in range(len(X)) if j != src)
    msg = InitCmd(ids[src], Pose(np.eye(3), np.zeros(3)), 1, rs, (), None)
    return decode(encode(Envelope(msg,phase,phase,src,int(phase * 1e9),0)))


def test_phase_ranges_average_both_ends():
    pr = PhaseRanges()
    pr.add(decode(encode(Envelope(InitCmd(1, Pose(np.eye(3), np.zeros(3)), 1, (Range(1, 2, 10.0, 0.1),), (), None),
                         1, 1, 0, 5, 0))))
    pr.add(decode(encode(Envelope(InitCmd(2, Pose(np.eye(3), np.zeros(3)), 1, (Range(2, 1, 12.0, 0.1),), (), None),
                         1, 1, 1, 7, 0))))
    assert pr.triples() == [(1, 2, 11.0)] and pr.tv_ns == 7


def test_tracker_core_steps_once_per_phase_and_tracks(tmp_path):
    from uavrel.trace import TraceWriter
    rng = np.random.default_rng(4)
    ids = [3, 5, 7, 9, 11, 13, 15, 17]
    p0 = rng.uniform(0, 40, size=(8, 3))
    v = rng.normal(0, 2, size=(8, 3))
    tw = TraceWriter(tmp_path / "trace" / "tracker.jsonl")
    core = TrackerCore(tw, WckfConfig(kf=KfConfig(range_sigma_m=0.05, sigma_a_mps2=0.5)))
    truth = []
    for ph in range(1, 7):
        X = p0 + ph * v
        truth.append(X)
        envs = [_env(s, X, ph, rng, ids) for s in range(8)]
        for e in envs[:-1]:
            core.on_init(e)
        if ph % 2:
            core.on_close(ph, set(ids), now_s=10.0 * ph)     # close before the last message
            assert core.steps == (ph - 1)                   # waits for the listed senders
            core.on_init(envs[-1], now_s=10.0 * ph)          # now complete: stepped
            assert core.steps == ph
        else:
            core.on_init(envs[-1])         # flushed by the next phase's first message
    core.flush_all()
    tw.close()
    recs = [r for r in read_trace(tmp_path / "trace" / "tracker.jsonl") if r["ev"] == "formation"]
    assert [r["phase"] for r in recs] == [1, 2, 3, 4, 5, 6]
    assert all(r["n_uavs"] == 8 for r in recs)
    assert all(r["senders"] == ids for r in recs)
    last = np.array([recs[-1]["positions"][str(i)] for i in ids])
    assert node_errors(last, truth[-1]).max() < 0.5


def test_tracker_core_gives_up_waiting_after_the_deadline(tmp_path):
    from uavrel.trace import TraceWriter
    rng = np.random.default_rng(5)
    ids = list(range(1, 7))
    X = rng.uniform(0, 30, size=(6, 3))
    tw = TraceWriter(tmp_path / "t.jsonl")
    core = TrackerCore(tw, missing_wait_s=2.0)
    for s in range(5):
        core.on_init(_env(s, X, 1, rng, ids), now_s=0.0)
    core.on_close(1, set(ids), now_s=0.0)
    core.poll(1.0)
    assert core.steps == 0
    core.poll(2.5)
    assert core.steps == 1
    core.on_init(_env(5, X, 1, rng, ids), now_s=3.0)      # after the step: counted as late
    assert core.late == 1 and core.steps == 1
