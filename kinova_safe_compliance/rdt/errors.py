"""The RDT area's exception."""

from kinova_safe_compliance.errors import KinovaSafeComplianceError


class RdtError(KinovaSafeComplianceError):
    """A malformed RDT datagram, an out-of-range field, or a bad RDT configuration.

    The message says what was received and what was expected, so a log line alone is enough to
    tell a short datagram from a wrong header or an unknown command.

    Attributes:
        cause: A short, stable name of what was wrong; for a refused datagram one of
            ``codec.REQUEST_FAULTS`` or ``codec.DATAGRAM_FAULTS``, which the box and the client
            count per cause.
    """

    cause = "invalid"

    def __init__(self, *args, cause: str | None = None):
        super().__init__(*args)
        if cause is not None:
            self.cause = cause
