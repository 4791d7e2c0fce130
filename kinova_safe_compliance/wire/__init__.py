"""The wire format of the 1 kHz topics: CDR bytes <-> arrays, checked (no ROS import).

The bottom layer of the package (see ``test/foundation/test_layers.py``): the nodes, the bag tools
and the offline replay read and write JointState and WrenchStamped through this one code, so a
message is accepted or rejected the same way live and from a bag.

- :mod:`~kinova_safe_compliance.wire.cdr`: constants, decoded shapes, direct readers, and rosbags'
  deserialiser for another encapsulation (big-endian CDR).
- :mod:`~kinova_safe_compliance.wire.joint_state`: :class:`JointStateIO`, the contract's joint order.
- :mod:`~kinova_safe_compliance.wire.wrench`: :class:`WrenchIO`.
- :mod:`~kinova_safe_compliance.wire.batch`: many messages at once (offline replay).
- :mod:`~kinova_safe_compliance.wire.topics`: the contract's topic names as attributes (imported on
  its own: it reads the contract at import).
"""

from kinova_safe_compliance.wire.batch import Batch, JointStateEncoder, WrenchEncoder, decode_batch
from kinova_safe_compliance.wire.cdr import (CdrError, DecodedJointState, DecodedWrench, Header, Stamp, deserialize,
                                             read_joint_state, read_wrench, typestore)
from kinova_safe_compliance.wire.joint_state import JointStateError, JointStateIO, decode_joint_state
from kinova_safe_compliance.wire.wrench import WrenchDecodeError, WrenchIO, WrenchValueError

__all__ = ["Batch", "CdrError", "DecodedJointState", "DecodedWrench", "Header", "JointStateEncoder", "JointStateError",
           "JointStateIO", "Stamp", "WrenchDecodeError", "WrenchEncoder", "WrenchIO", "WrenchValueError",
           "decode_batch", "decode_joint_state", "deserialize", "read_joint_state", "read_wrench", "typestore"]
