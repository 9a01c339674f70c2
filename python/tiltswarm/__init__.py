"""tiltswarm from Python: the multi-tilt tricopter core, the NI/passivity analysis and formation
environments, built from the Rust crates of this repository (no second implementation).

- ``Fleet``: N vehicles of the pure core (``sitl::core``) stepped together, NumPy in and out.
- ``Scenario``, ``analyze``: scenario files loaded and validated as ``offboard`` does, and the
  analysis ``offboard analyze --json`` prints.
- ``Formation``: the scenario's distributed law (19) with its phases.
- ``identify_channel``: the NI-constrained identification of one channel.
- ``tiltswarm.envs``: ``formation_v0`` (PettingZoo ParallelEnv), ``hover_v0`` (gymnasium).

Frames: NED world (x north, y east, z down), FRD body, SI units, radians. See docs/python.md.
"""

from ._core import (
    CHANNELS,
    DEFAULT_DT,
    Fleet,
    Formation,
    Scenario,
    ScenarioError,
    analyze,
    identify_channel,
    param_names,
)

__all__ = [
    "CHANNELS",
    "DEFAULT_DT",
    "Fleet",
    "Formation",
    "Scenario",
    "ScenarioError",
    "analyze",
    "identify_channel",
    "param_names",
]
