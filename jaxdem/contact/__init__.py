"""Contact laws and effects, each written for one contact and vectorised by the caller.

``registry`` holds what a scenario can select (tangential laws, rolling models, effects) with
their parameters and per-contact history; ``hertz_mindlin`` (the normal and tangential laws),
``rolling`` (rolling resistance), ``restitution`` (velocity-dependent restitution) and
``asperity`` (a random friction field on walls) register
their entries on import; ``law`` composes the selected ones for one contact.
"""

from jaxdem.contact import asperity, hertz_mindlin, restitution, rolling  # noqa: F401  (they register their entries)
from jaxdem.contact.hertz_mindlin import hertz_mindlin_force, hertz_mindlin_strict_force
from jaxdem.contact.law import ContactLaw, Contacts, PairProps, contact_loads
from jaxdem.contact.registry import EffectChoice, Entry, HistoryLeaf, Param, register
from jaxdem.contact.rolling import rolling_constant_torque, rolling_elastic_plastic

__all__ = [
    "ContactLaw",
    "Contacts",
    "EffectChoice",
    "Entry",
    "HistoryLeaf",
    "PairProps",
    "Param",
    "contact_loads",
    "hertz_mindlin_force",
    "hertz_mindlin_strict_force",
    "register",
    "rolling_constant_torque",
    "rolling_elastic_plastic",
]
