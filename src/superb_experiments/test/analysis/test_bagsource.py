"""Reading one run's messages by topic (`analysis.bagsource`)."""

from __future__ import annotations

from pathlib import Path

from superb_experiments.analysis.bagsource import open_run
from superb_experiments.analysis.synthetic_bags import SyntheticRunSpec, write_run


def test_messages_of_a_topic_the_bag_lacks_are_none(tmp_path: Path) -> None:
    """rosbags reads every connection when it is given none: asking for an absent topic must
    not turn into reading the whole bag."""
    tr = write_run(tmp_path, SyntheticRunSpec(run_id="r", campaign="c", dof=1,
                                              build="balanced"))
    src = open_run(tr.path)
    try:
        assert "diagnostics" not in src.topics
        assert list(src.messages(["diagnostics"])) == []
        got = {topic for topic, _ns, _m in src.messages(["joint_states", "diagnostics"])}
        assert got == {"joint_states"}
    finally:
        src.close()
