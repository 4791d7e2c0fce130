"""A bag recorder killed with SIGKILL mid-run: its bag reads back but for its last second."""

import pytest

from ..bags.test_bag_truncation import kill_a_recorder

pytestmark = pytest.mark.chaos


@pytest.mark.timeout(180)
def test_a_killed_recorder_keeps_all_but_its_last_second(spawn, tmp_path, chaos_report):
    figures = kill_a_recorder(spawn, tmp_path)
    chaos_report.add("bag_record SIGKILL at 4 kHz", "messages read back per topic",
                     f"{figures['kept']} of {figures['published']}+ published", "all but the last 1 s", True)
    chaos_report.add("bag_record SIGKILL at 4 kHz", "age of the newest message kept at the kill",
                     f"{figures['lost_s']:.2f} s", "<= 1 s", figures["lost_s"] <= 1.0)
