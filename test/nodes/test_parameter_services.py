"""Every node answers the parameter services as ros2cli calls them (issue #18).

``ros2 param dump`` lists the node's parameters (``list_parameters``), gets all of them in one
request (``get_parameters``) and ``ros2 param describe`` asks for their descriptors
(``describe_parameters``). rclpy answers no value at all for a get request naming one unset
parameter, so every parameter must hold a value, empty arrays included.
"""

from __future__ import annotations

import time

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from kinova_safe_compliance.contract import load_contract
from kinova_safe_compliance.nodes.gen3_driver import Gen3DriverNode
from kinova_safe_compliance.nodes.qp_controller import QpControllerNode
from kinova_safe_compliance.nodes.torque_estimator import TorqueEstimatorNode
from kinova_safe_compliance.nodes.wrench_publisher import WrenchPublisherNode

NODES = {"gen3_driver": Gen3DriverNode, "wrench_publisher": WrenchPublisherNode,
         "torque_estimator": TorqueEstimatorNode, "qp_controller": QpControllerNode}
WAIT_S = 20.0


def call(executor, client, request):
    future = client.call_async(request)
    deadline = time.monotonic() + WAIT_S
    while not future.done():
        assert time.monotonic() < deadline, f"no answer from {client.srv_name}"
        executor.spin_once(timeout_sec=0.01)
    return future.result()


@pytest.mark.parametrize("name", list(NODES))
def test_list_get_and_describe_answer_every_parameter(name, rclpy_context):
    # spin_mode executor: the in-process rig spins the standard executor; the driver's simulated
    # F/T box binds any free port (0), so no two tests collide
    overrides = {"gen3_driver": {"ft_box.port": 0}}.get(name, {})
    node = NODES[name](context=rclpy_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {"spin_mode": "executor", **overrides}.items()])
    peer = rclpy.create_node("parameter_services_peer", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    executor.add_node(peer)
    try:
        clients = {srv: peer.create_client(kind, f"/{name}/{srv}") for srv, kind in
                   (("list_parameters", ListParameters), ("get_parameters", GetParameters),
                    ("describe_parameters", DescribeParameters))}
        names = call(executor, clients["list_parameters"], ListParameters.Request()).result.names
        contract = set(load_contract().parameters(name))
        assert contract <= set(names), sorted(contract - set(names))
        values = call(executor, clients["get_parameters"], GetParameters.Request(names=names)).values
        assert len(values) == len(names)
        unset = [n for n, v in zip(names, values) if v.type == ParameterType.PARAMETER_NOT_SET]
        assert unset == []
        described = call(executor, clients["describe_parameters"],
                         DescribeParameters.Request(names=names)).descriptors
        assert [d.name for d in described] == list(names)
        for d, v in zip(described, values):
            assert d.type == v.type, d.name
            if d.name in contract:
                assert d.description, d.name  # with its unit, from the contract
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()
