"""Set and get a node's parameters over DDS (rcl_interfaces SetParameters / GetParameters), as
``ros2 param set`` would: for the tests that change parameters of a running node."""

from __future__ import annotations

from typing import Any


def set_parameter(ros_graph: Any, node_name: str, name: str, value: Any) -> Any:
    """SetParameters of one parameter of ``node_name``; returns its SetParametersResult."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = _client(ros_graph, SetParameters, f"/{node_name}/set_parameters")
    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return ros_graph.call(client, req).results[0]


def get_parameter(ros_graph: Any, node_name: str, name: str) -> Any:
    """The current value of one parameter of ``node_name`` (a Python value)."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    client = _client(ros_graph, GetParameters, f"/{node_name}/get_parameters")
    (value,) = ros_graph.call(client, GetParameters.Request(names=[name])).values
    return parameter_value_to_python(value)


def _client(ros_graph: Any, srv_type: Any, service: str) -> Any:
    clients = ros_graph.__dict__.setdefault("_parameter_clients", {})
    if service not in clients:
        clients[service] = ros_graph.node.create_client(srv_type, service)
    return clients[service]
