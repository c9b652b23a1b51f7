"""Per-member status codes and overflow flags.

Status is reported per batch member instead of raising (Diffrax style): a member that fails
keeps its code, step, time and particle, and the others run on. Overflow flags are not
failures: the driver grows the buffer and redoes the chunk.
"""

OK = 0
NONFINITE = 1  # a position or velocity became NaN/inf
OVERLAP = 2  # an overlap beyond model.max_overlap of the smaller radius
NEIGHBOR_OVERFLOW = 3  # a buffer could not be grown enough (reported by the driver)

NAMES = {OK: "ok", NONFINITE: "non-finite state", OVERLAP: "overlap beyond limit",
         NEIGHBOR_OVERFLOW: "neighbour-list overflow"}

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
