"""The lockstep graph in one process: the nodes' cores stepped in the graph's order, without DDS.

``scripts/reproduce`` runs its trials here by default (``--engine offline``) and ``scripts/bench``
times it for ``offline_realtime_factor``; ``--engine graph`` and ``scripts/demo`` run the nodes.

* :mod:`.loop` — :class:`LockstepEngine`, one run: the order of a step, the pairing, what is not modelled.
* :mod:`.ft_link` — the driver's simulated Net F/T box and the wrench publisher's RDT client.
* :mod:`.parameters` — each node's parameters as ``bringup --mode lockstep`` gives them.
* :mod:`.recording` — the bag the graph's recorder would have written.

No ROS import (the replay layer, next to :mod:`kinova_safe_compliance.bags`).
"""

from kinova_safe_compliance.engine.ft_link import FtLink
from kinova_safe_compliance.engine.loop import COMPONENTS, PUBLISHED, EngineError, LockstepEngine
from kinova_safe_compliance.engine.parameters import lockstep_parameters, unsupported
from kinova_safe_compliance.engine.recording import Recording

__all__ = ["COMPONENTS", "PUBLISHED", "EngineError", "FtLink", "LockstepEngine", "Recording", "lockstep_parameters",
           "unsupported"]
