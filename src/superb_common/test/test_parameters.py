"""NodeParameters on a real rclpy node (in-process, private context): read-only refused, ranges
and choices refused, the cross-parameter check at start-up and at run time, apply after the
store."""

from __future__ import annotations

from typing import Any

import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from superb_common import NodeParameters, NodeRunner, Param, ParameterError

TABLE = {
    "channel": Param("can0", "bus channel", read_only=True),
    "limit": Param(0.05, "a limit, rad", bounds=(1e-5, 1.0)),
    "window": Param(0.2, "a window the limit must stay below, rad", bounds=(1e-5, 3.0),
                    read_only=True),
    "count": Param(3, "an integer", bounds=(1, 10)),
    "storage": Param("mcap", "storage", choices=("mcap", "sqlite3")),
}


def check(values: dict[str, Any], _changed: Any) -> str | None:
    if values["limit"] >= values["window"]:
        return f"limit {values['limit']} must stay below window {values['window']}"
    return None


@pytest.fixture()
def runner():
    with NodeRunner(private_context=True, handle_signals=False, executor="single") as r:
        yield r


def make(runner: NodeRunner, overrides: list[Parameter] | None = None
         ) -> tuple[NodeParameters, list[tuple[dict[str, Any], list[str]]]]:
    node = runner.add(Node("params_probe", context=runner.context,
                           parameter_overrides=overrides or []))
    params = NodeParameters(node)
    params.declare_all(TABLE)
    applied: list[tuple[dict[str, Any], list[str]]] = []
    params.on_change(lambda values, changed: applied.append((dict(values), list(changed))),
                     check)
    return params, applied


def test_read_only_range_choices_and_cross_checks_refuse_with_a_reason(runner) -> None:
    params, applied = make(runner)
    node = params.node
    assert node.describe_parameter("channel").read_only
    assert not node.describe_parameter("limit").read_only
    (res,) = node.set_parameters([Parameter("channel", value="can1")])
    assert not res.successful and "read-only" in res.reason
    (res,) = node.set_parameters([Parameter("limit", value=5.0)])
    assert not res.successful and "out of range" in res.reason
    (res,) = node.set_parameters([Parameter("count", value=11)])
    assert not res.successful and "out of range" in res.reason
    (res,) = node.set_parameters([Parameter("storage", value="zip")])
    assert not res.successful and "mcap, sqlite3" in res.reason
    (res,) = node.set_parameters([Parameter("limit", value=0.5)])  # in range, above window
    assert not res.successful and "below window" in res.reason
    assert applied == []
    assert params.values() == {"channel": "can0", "limit": 0.05, "window": 0.2, "count": 3,
                               "storage": "mcap"}


def test_an_accepted_change_is_stored_then_applied(runner) -> None:
    params, applied = make(runner)
    (res,) = params.node.set_parameters([Parameter("limit", value=0.01)])
    assert res.successful
    assert applied == [({"channel": "can0", "limit": 0.01, "window": 0.2, "count": 3,
                         "storage": "mcap"}, ["limit"])]
    # someone else's parameter is neither checked nor applied here
    (res,) = params.node.set_parameters([Parameter("use_sim_time", value=False)])
    assert res.successful and len(applied) == 1
    assert params.runtime_names() == ["limit", "count", "storage"]


def test_start_up_values_are_checked_too(runner) -> None:
    with pytest.raises(ParameterError, match="below window"):
        make(runner, [Parameter("limit", value=0.3)])


def test_start_up_values_outside_a_range_or_the_choices_are_refused(runner) -> None:
    node = runner.add(Node("range_probe", context=runner.context,
                           parameter_overrides=[Parameter("limit", value=2.0),
                                                Parameter("storage", value="zip")]))
    params = NodeParameters(node)
    with pytest.raises(InvalidParameterValueException):
        params.declare("limit", 0.05, "a limit", bounds=(1e-5, 1.0))
    with pytest.raises(ParameterError, match="storage must be one of mcap, sqlite3"):
        params.declare("storage", "mcap", "storage", choices=("mcap", "sqlite3"))
