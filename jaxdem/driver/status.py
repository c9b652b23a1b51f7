"""Per-member status codes and overflow flags.

Status is reported per batch member instead of raising (Diffrax style): a member that fails
keeps its code, step, time and particle, and the others run on. Overflow flags are not
failures: the driver grows the buffer and redoes the chunk.
"""

from __future__ import annotations

import enum


class Status(enum.IntEnum):
    """What became of one batch member, from the engine to the campaign store and report.

    The engine sets the first three failure codes inside the step; the driver
    ``NEIGHBOR_OVERFLOW``; the experiment ``FLAGGED`` (KPIs computed, a flag set: a result)
    and ``KPI_ERROR``; a campaign ``RUNNER_ERROR`` (the runner raised). ``label`` starts the
    human-readable message of every status.
    """

    OK = 0
    NONFINITE = 1  # a position or velocity became NaN/inf
    OVERLAP = 2  # an overlap beyond model.max_overlap of the smaller radius
    NEIGHBOR_OVERFLOW = 3  # a buffer could not be grown enough (reported by the driver)
    FLAGGED = 16
    KPI_ERROR = 17
    RUNNER_ERROR = 18

    @property
    def label(self) -> str:
        return _LABELS[self]

    @property
    def failed(self) -> bool:
        """A failure to retry ('ok' and 'flagged' are results)."""
        return self not in (Status.OK, Status.FLAGGED)

    @property
    def remedy(self) -> dict[str, float]:
        """The retry's change: neighbour capacity x 2 for an overflow; dt x 0.5 for any other
        failure (a contact resolved over more steps; the cheapest change that most often
        helps); nothing for a result."""
        if not self.failed:
            return {}
        return {"capacity_scale": 2.0} if self is Status.NEIGHBOR_OVERFLOW else {"dt_scale": 0.5}

    @classmethod
    def parse(cls, message: str) -> Status:
        """The status of a message in the text form (stored records written before the code
        was kept, runners that return text): the label it starts with; a runner error that
        names the neighbour buffers is an overflow."""
        if message.startswith(_LABELS[cls.RUNNER_ERROR]) and "neighbour buffers" in message:
            return cls.NEIGHBOR_OVERFLOW
        for code, label in sorted(_LABELS.items(), key=lambda kv: -len(kv[1])):
            if message.startswith(label):
                return code
        return cls.RUNNER_ERROR


_LABELS = {Status.OK: "ok", Status.NONFINITE: "non-finite state",
           Status.OVERLAP: "overlap beyond limit",
           Status.NEIGHBOR_OVERFLOW: "neighbour-list overflow", Status.FLAGGED: "flagged",
           Status.KPI_ERROR: "KPI error", Status.RUNNER_ERROR: "runner error"}

# the codes as plain ints, for the traced step
OK, NONFINITE, OVERLAP = int(Status.OK), int(Status.NONFINITE), int(Status.OVERLAP)


class BufferOverflowError(RuntimeError):
    """The driver could not grow a buffer enough (its members' status: NEIGHBOR_OVERFLOW)."""


OVERFLOW_CELLS = 1  # jax-md cell list or neighbour list (the single or the fine-class list)
OVERFLOW_PAIRS = 2
OVERFLOW_WALL_ROWS = 4
OVERFLOW_WALL_SLOTS = 8
OVERFLOW_COARSE = 16  # the coarse-class jax-md list (classes.py)
OVERFLOW_CROSS = 32  # the fine-to-coarse cell capacity or row width (classes.py)
OVERFLOW_CONTACTS = 64  # more touching pairs than the law evaluates per step (forces.py)
OVERFLOW_WALL_CONTACTS = 128  # more touching wall slots than the law evaluates per step
OVERFLOW_WALL_CANDIDATES = 256  # more filled wall slots than the packed list holds
OVERFLOW_LISTS = OVERFLOW_CELLS | OVERFLOW_COARSE | OVERFLOW_CROSS  # reallocate the nbrs


OVERFLOW_NAMES = {OVERFLOW_CELLS: "neighbour list", OVERFLOW_PAIRS: "pairs",
                  OVERFLOW_WALL_ROWS: "wall_rows", OVERFLOW_WALL_SLOTS: "wall_slots",
                  OVERFLOW_COARSE: "coarse list", OVERFLOW_CROSS: "cross cells",
                  OVERFLOW_CONTACTS: "contacts", OVERFLOW_WALL_CONTACTS: "wall_contacts",
                  OVERFLOW_WALL_CANDIDATES: "wall_candidates"}


def overflow_names(flags: int) -> list[str]:
    """The buffers an overflow word names (``Capacities`` fields and the jax-md lists)."""
    return [name for bit, name in OVERFLOW_NAMES.items() if flags & bit]
