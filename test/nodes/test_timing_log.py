"""TimingLog: rows added at one time, values filled in later, one .npz at the end."""

import math

import numpy as np

from kinova_safe_compliance.nodes.common.timing import TimingLog


def test_rows_filled_in_later_are_saved_with_their_late_values(tmp_path):
    log = TimingLog(str(tmp_path / "t.npz"), ("step_s", "latency_us", "on_time"))
    rows = [log.add(0.001 * k, math.nan, 0.0) for k in range(3)]
    assert rows == [0, 1, 2] and len(log) == 3
    log.set("latency_us", 1, 1500.0)  # step 1 answered after step 2 was published
    log.set("latency_us", 0, 400.0)
    log.set("on_time", 0, 1.0)
    d = np.load(log.save())
    assert d["latency_us"][0] == 400.0 and d["latency_us"][1] == 1500.0 and math.isnan(d["latency_us"][2])
    assert d["on_time"].tolist() == [1.0, 0.0, 0.0]
    assert not (tmp_path / "t.npz.partial.npz").exists()


def test_an_empty_path_turns_the_log_off():
    log = TimingLog("", ("a",))
    assert log.add(1.0) == -1 and len(log) == 0
    log.set("a", 0, 2.0)  # no row, no error: nothing is kept
    assert log.save() is None
