"""The package's root exception.

Each area (description, dynamics, simulation, RDT, estimation, control, contract) derives its own
exception from :class:`KinovaSafeComplianceError`, so a caller can catch one area or everything.
Messages name what was received and what would have been valid.
"""


class KinovaSafeComplianceError(Exception):
    """Root of every exception raised on purpose by this package.

    Attributes:
        cause: a short, stable name of what was wrong (``undecodable``, ``names``, ``length``,
            ``non_finite``, ``frame``, ``stamp``, ...): nodes count rejected inputs per cause in
            their diagnostics, so a flood of one kind of bad input shows as such.
    """

    cause = "invalid"

    def __init__(self, *args, cause: str | None = None):
        super().__init__(*args)
        if cause is not None:
            self.cause = cause
