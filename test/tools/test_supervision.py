"""The supervision policy and the graph's aggregate status, without processes."""

from kinova_safe_compliance.tools.supervision import ERROR, OK, STALE, WARN, Action, Supervisor

NODES = ("wrench_publisher", "torque_estimator", "qp_controller", "gen3_driver")


def test_the_driver_outlives_the_others_in_realtime_and_restarts_are_bounded():
    keep = Supervisor(NODES, lockstep=False, restart=False)
    assert keep.exited("qp_controller", -9) is Action.KEEP
    again = Supervisor(NODES, lockstep=False, restart=True, max_restarts=2)
    actions = []
    for _ in range(3):
        actions.append(again.exited("torque_estimator", 1))
        if actions[-1] is Action.RESTART:
            again.restarted("torque_estimator")
    assert actions == [Action.RESTART, Action.RESTART, Action.KEEP]
    assert again.nodes["torque_estimator"].restarts == 2


def test_the_driver_ending_or_a_lockstep_loss_stops_the_graph():
    assert Supervisor(NODES, False, True).exited("gen3_driver", 0) is Action.FINISHED
    assert Supervisor(NODES, False, True).exited("gen3_driver", -11) is Action.STOP
    assert Supervisor(NODES, True, True).exited("qp_controller", -9) is Action.STOP


def test_the_graph_status_is_its_worst_node():
    sup = Supervisor(NODES, lockstep=False, restart=False, stale_after_s=3.0)
    assert sup.graph_status(0.0)[0] == STALE  # nothing reported yet
    for name in NODES:
        sup.report(name, OK, "fine", 10.0)
    assert sup.graph_status(11.0)[:2] == (OK, "all nodes OK")
    sup.report("torque_estimator", WARN, "wrench stale: residual only", 11.0)
    assert sup.graph_status(12.0)[:2] == (WARN, "torque_estimator: wrench stale: residual only")
    sup.exited("qp_controller", -9)
    level, message, values = sup.graph_status(12.5)
    assert level == ERROR and "qp_controller: exited with code -9" in message
    assert values["qp_controller process"] == "exited (-9)" and values["gen3_driver level"] == "OK"
    assert sup.graph_status(14.5)[2]["gen3_driver level"] == "STALE"  # 4.5 s since its last report
    sup.restarted("qp_controller")
    assert sup.graph_status(14.5)[2]["qp_controller message"] == "no diagnostics"
