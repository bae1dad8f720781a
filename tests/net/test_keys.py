from __future__ import annotations

import pytest

from uavrel.net.keys import Keys, KeyspaceError


def test_keys_round_trip_and_isolation():
    k = Keys("run-1")
    assert k.radio(3, "state") == "uavrel/run-1/radio/3/state"
    assert k.parse_radio(k.radio(12, "init")) == (12, "init")
    assert k.parse_radio("uavrel/run-2/radio/3/state") is None          # another run
    assert k.parse_radio("uavrel/run-1/radio/x/state") is None
    assert k.parse_radio("uavrel/run-1/radio/3/bogus") is None
    assert k.parse_uav_ctrl(k.uav_ctrl(4, "report")) == (4, "report")
    assert k.parse_alive(k.alive(9)) == "9" and k.parse_alive(k.alive("sched")) == "sched"


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "x" * 65, "a b", "$x"])
def test_bad_run_ids_rejected(bad):
    with pytest.raises(KeyspaceError):
        Keys(bad)
