"""hover_v0: a gymnasium Env of one tricopter (the pure vehicle core, ``Fleet`` of 1) that must
reach and hold a hover target, acting with setpoints.

One step is one control period of ``control_dt`` (0.02 s, 50 Hz), ``control_dt / physics_dt``
physics steps. NED (m), radians, seconds.

- Observation (float64, shape (12,)): position error p_n - target (3), v_n (3), roll, pitch,
  yaw (3), body rates p, q, r (3), as the vehicle estimates them (``Fleet.estimate``).
- Sensors: ``profile`` as ``Fleet(profile=...)`` / ``sitl --profile``: "ideal" (default; the
  estimate is the truth), "vision" or "gnss". Reward, termination and ``info["error_m"]`` use
  the truth.
- Action (float64, shape (6,), in [-1, 1]): the setpoint relative to the target,
  [x_d, y_d, z_d, roll_d, pitch_d, yaw_d] = [target, 0, 0, 0] + ``ACTION_SCALE`` * a
  (2 m per axis, 0.3 rad roll/pitch, pi/2 yaw). a = 0 asks for the target itself.
- Reward: -(|p_n - target|^2 + 0.1 |(roll, pitch, yaw)|^2 + 0.01 |a|^2).
- Termination: the vehicle touches the ground or goes 20 m from the target; truncation after
  ``max_episode_steps`` (500 = 10 s).
- Seeding: ``reset(seed=...)`` seeds ``np_random`` (gymnasium's rule), which draws the start:
  target + U(-1, 1) m per axis, yaw U(-0.5, 0.5) rad, hovering, then the fleet's seed (an
  integer in [0, 2^32): sensor noise and gusts). Given the seed an episode is deterministic.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .._core import Fleet

ACTION_SCALE = np.array([2.0, 2.0, 2.0, 0.3, 0.3, np.pi / 2])
DEFAULT_TARGET = np.array([0.0, 0.0, -3.0])
MAX_DISTANCE_M = 20.0


class HoverEnv(gym.Env):
    """See the module docstring. ``HoverEnv(target=(0, 0, -3), params=None, ...)``."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        target=DEFAULT_TARGET,
        params=None,
        control_dt: float = 0.02,
        physics_dt: float = 1e-3,
        max_episode_steps: int = 500,
        render_mode=None,
        profile: str = "ideal",
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: hover_v0 has no renderer; accepted: None")
        self.render_mode = None
        self.target = np.asarray(target, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(self.target)) or self.target[2] > -1.5:
            raise ValueError(f"target {self.target}: must be finite and at least 1.5 m above the ground (NED z <= -1.5)")
        substeps = control_dt / physics_dt
        if not (np.isfinite(substeps) and substeps >= 1 and abs(substeps - round(substeps)) < 1e-9 * substeps):
            raise ValueError(f"control_dt = {control_dt}: must be a whole number of physics steps of {physics_dt} s")
        self.substeps = int(round(substeps))
        self.control_dt = float(control_dt)
        self.max_episode_steps = int(max_episode_steps)
        self.fleet = Fleet(1, params=params, profile=profile, dt=physics_dt, positions=self.target.reshape(1, 3))
        self.profile = self.fleet.profile
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(12,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float64)
        self.steps = 0

    def _obs(self):
        s = self.fleet.estimate[0]
        o = s[0:12].copy()
        o[0:3] -= self.target
        return o

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        p0 = self.target + self.np_random.uniform(-1.0, 1.0, size=3)
        yaw0 = self.np_random.uniform(-0.5, 0.5, size=1)
        fleet_seed = int(self.np_random.integers(0, 2**32))
        self.fleet.reset(positions=p0.reshape(1, 3), yaw=yaw0, seed=fleet_seed)
        self.steps = 0
        return self._obs(), {"t": 0.0}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (6,):
            raise ValueError(f"action: expected shape (6,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action = {a}: every entry must be finite")
        sp = np.concatenate([self.target, np.zeros(3)]) + ACTION_SCALE * a
        self.fleet.step(sp.reshape(1, 6), steps=self.substeps)
        self.steps += 1
        obs = self._obs()
        truth = self.fleet.state[0]
        err = float(np.linalg.norm(truth[0:3] - self.target))
        reward = -(err**2 + 0.1 * float(np.sum(truth[6:9] ** 2)) + 0.01 * float(np.sum(a**2)))
        terminated = bool(self.fleet.on_ground[0] or err > MAX_DISTANCE_M or not np.all(np.isfinite(obs)))
        truncated = self.steps >= self.max_episode_steps and not terminated
        return obs, reward, terminated, truncated, {"t": self.fleet.time, "error_m": err}

    def render(self):
        return None
