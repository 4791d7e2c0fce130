"""What every node shares: contract-driven QoS and parameters, main(); the wire codecs re-exported."""

from kinova_safe_compliance.nodes.common.main import run_node
from kinova_safe_compliance.nodes.common.parameters import ContractParameters
from kinova_safe_compliance.nodes.common.qos import qos_for
from kinova_safe_compliance.wire import JointStateError, JointStateIO

__all__ = ["ContractParameters", "JointStateError", "JointStateIO", "qos_for", "run_node"]
