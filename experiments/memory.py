"""Device memory of a batch from the scenario alone, checked before any compute."""

from __future__ import annotations


def memory_estimate(scn, material: str) -> int:
    """Device bytes of one member of ``material`` (``jaxdem.setup.sizing.member_bytes``), from the
    scenario alone: the padded counts and the buffer sizes every member of it gets."""
    from experiments.procedure import member_hint
    from jaxdem.setup.sizing import bytes_before_build

    return bytes_before_build(member_hint(scn, material), scn.simulation.get("skin"))


def check_memory(scn, material: str, members: int, fraction: float = 0.9) -> None:
    """Refuse, before any compute, a batch whose estimate exceeds the device's memory."""
    from experiments.scenario import ScenarioError
    from jaxdem.setup.sizing import memory_shortfall

    short = memory_shortfall(memory_estimate(scn, material) * members, fraction)
    if short is not None:
        raise ScenarioError(f"memory: {members} members of {scn.name} {material}: {short}; "
                            "run fewer replicates per call or a smaller scale")
