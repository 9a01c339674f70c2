"""formation_v0: a PettingZoo ParallelEnv of N tricopters (the pure vehicle core, ``Fleet``) flying
a scenario's formation, with the scenario's graph, phases and distributed law (19) as baseline.

One env step is one control period of the scenario (1 / controller.rate_hz, 50 Hz for
paper-case-study), ``substeps`` physics steps of ``physics_dt``. Everything is NED (m), radians,
seconds. Agents are ``agent_1`` .. ``agent_N`` (agent k of the scenario file, sysid k).

Observation of agent i (float64, shape (12 + 6 + 6 + 1 + 7 D [+ 6],), D = the graph's largest
degree) -- its own state and what (19) lets it use, nothing else:

====================  ====  ==========================================================
block                 size  content
====================  ====  ==========================================================
own state             12    p_n (3), v_n (3), roll/pitch/yaw (3), body rates p, q, r (3),
                            as the agent estimates them (``Fleet.estimate``)
own offset h_i        6     the phase's formation offset of agent i
pinned reference      6     w_0i * r(t) (zero for agents not pinned to the leader)
pinning gain          1     w_0i
neighbour slot k < D  7     (y_j - h_j) (6) and w_ij (1) of its k-th neighbour, y_j as
                            j estimates it (``Fleet.estimated_outputs``); zeros if none
baseline (residual)   6     u_i of (19) at this tick (action_mode="residual" only)
====================  ====  ==========================================================

Actions (float64, shape (6,)):

- ``action_mode="setpoint"``: the setpoint x_d, y_d, z_d, roll_d, pitch_d, yaw_d itself, in
  the box ``SETPOINT_LOW`` .. ``SETPOINT_HIGH``.
- ``action_mode="residual"``: a correction in [-1, 1]^6 on top of (19):
  u_i = u_i^(19) + residual_scale * a (``RESIDUAL_SCALE`` by default). Zero actions fly (19).

Reward of agent i after the step, -(w_error e_i^2 + w_separation sum_j max(0, d_min - d_ij)^2 +
w_effort |U_i - U_hover|^2 / (m g)^2): e_i = |p_i - (r + h_i)| (position error, m), d_ij the
distance to every other agent, d_min the scenario's checks.min_separation_m (0.5 m if unset),
U_i the body wrench the vehicle's SMC demanded (N, N m) and U_hover = (0, 0, -m g, 0, 0, 0).

An episode follows the scenario's phases for max_cycles steps (default duration_s * rate_hz,
then every agent is truncated). If any vehicle touches the ground, leaves the arena (50 m from
its target) or goes non-finite, the formation has failed: every agent is terminated.

Sensors: ``profile`` is the fleet's sensor profile (``Fleet(profile=...)``, as ``sitl --profile``):
"ideal" (default; the estimate is the truth), "vision" or "gnss". Observations and the
baseline (19) use the estimates (what an agent knows and sends); rewards, termination and the
info's errors use the truth.

Seeding: ``reset(seed=...)`` seeds the env's generator, which draws the initial positions
(spawn points at take-off height plus U(-init_noise_m, init_noise_m) per axis) and then the
fleet's seed (an integer in [0, 2^32), ``Fleet.reset(seed=...)``: sensor noise and gusts); the
spaces are seeded by the caller (``action_space(agent).seed(...)``), as PettingZoo specifies.
Given the seed an episode is deterministic.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec

from .._core import Fleet, Formation, Scenario

SETPOINT_LOW = np.array([-50.0, -50.0, -30.0, -0.5, -0.5, -np.pi])
SETPOINT_HIGH = np.array([50.0, 50.0, 0.0, 0.5, 0.5, np.pi])
RESIDUAL_SCALE = np.array([1.0, 1.0, 1.0, 0.2, 0.2, 0.5])
DEFAULT_WEIGHTS = {"error": 1.0, "separation": 10.0, "effort": 0.1}
ARENA_M = 50.0
DEFAULT_MIN_SEPARATION_M = 0.5
DEFAULT_TAKEOFF_ALT_M = 2.5


class FormationEnv(ParallelEnv):
    """See the module docstring. ``FormationEnv(scenario=None, action_mode="setpoint", ...)``."""

    metadata = {"name": "tiltswarm_formation_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        scenario=None,
        action_mode: str = "setpoint",
        max_cycles: int | None = None,
        physics_dt: float = 1e-3,
        init_noise_m: float = 0.1,
        params=None,
        reward_weights: dict | None = None,
        residual_scale=None,
        render_mode=None,
        profile: str = "ideal",
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: formation_v0 has no renderer; accepted: None")
        if action_mode not in ("setpoint", "residual"):
            raise ValueError(f"action_mode {action_mode!r}: accepted: 'setpoint', 'residual'")
        self.render_mode = None
        self.scenario = Scenario.builtin("paper-case-study") if scenario is None else Scenario(scenario)
        self.formation = Formation(self.scenario)
        self.action_mode = action_mode
        self.control_dt = self.formation.dt
        substeps = self.control_dt / physics_dt
        if not (np.isfinite(substeps) and substeps >= 1 and abs(substeps - round(substeps)) < 1e-9 * substeps):
            raise ValueError(
                f"physics_dt = {physics_dt}: the control period {self.control_dt} s must be a whole number of physics steps"
            )
        self.substeps = int(round(substeps))
        if not (np.isfinite(init_noise_m) and init_noise_m >= 0):
            raise ValueError(f"init_noise_m = {init_noise_m}: must be finite and >= 0")
        self.init_noise_m = float(init_noise_m)
        weights = dict(DEFAULT_WEIGHTS)
        for k, v in (reward_weights or {}).items():
            if k not in weights:
                raise ValueError(f"reward_weights: unknown key {k!r}; accepted: {', '.join(weights)}")
            weights[k] = float(v)
        self.reward_weights = weights
        self.residual_scale = RESIDUAL_SCALE.copy() if residual_scale is None else np.asarray(residual_scale, dtype=np.float64).reshape(6)
        n = self.scenario.agents
        self.n = n
        self.possible_agents = [f"agent_{i + 1}" for i in range(n)]
        self.agents = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.neighbours = self.scenario.neighbours
        self.pinning = np.asarray(self.scenario.pinning, dtype=np.float64)
        self.max_degree = max((len(nb) for nb in self.neighbours), default=0)
        self.obs_dim = 12 + 6 + 6 + 1 + 7 * self.max_degree + (6 if action_mode == "residual" else 0)
        alt = self.scenario.takeoff_alt_m or DEFAULT_TAKEOFF_ALT_M
        self.start_positions = self.scenario.spawn.copy()
        self.start_positions[:, 2] = -alt
        self.max_cycles = int(round(self.scenario.duration_s / self.control_dt)) if max_cycles is None else int(max_cycles)
        # As `offboard run` does for a sitl plant: the scenario's steady wind into WIND_N/E/D
        # (which act with the vehicle's WIND_DRAG); entries of `params` win.
        fleet_params = {}
        wind = self.scenario.wind_ned_mps
        if wind is not None:
            fleet_params.update({"WIND_N": wind[0], "WIND_E": wind[1], "WIND_D": wind[2]})
        if params is not None:
            if not isinstance(params, dict):
                raise TypeError(f"params: expected None or a dict {{NAME: value}} (names of tiltswarm.param_names()), got {type(params).__name__}")
            fleet_params.update(params)
        self.fleet = Fleet(n, params=fleet_params, profile=profile, dt=physics_dt, positions=self.start_positions)
        self.profile = self.fleet.profile
        p = self.fleet.params
        self._mg = p["VEH_MASS"] * p["VEH_GRAVITY"]
        self._hover_wrench = np.array([0.0, 0.0, -self._mg, 0.0, 0.0, 0.0])
        self.min_separation_m = self.scenario.min_separation_m or DEFAULT_MIN_SEPARATION_M
        self._obs_spaces = {
            a: spaces.Box(-np.inf, np.inf, shape=(self.obs_dim,), dtype=np.float64) for a in self.possible_agents
        }
        if action_mode == "setpoint":
            self._act_spaces = {a: spaces.Box(SETPOINT_LOW, SETPOINT_HIGH, dtype=np.float64) for a in self.possible_agents}
        else:
            self._act_spaces = {a: spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float64) for a in self.possible_agents}
        self._np_random, _ = seeding.np_random(None)
        self.t = 0.0
        self.cycles = 0
        self._baseline = np.zeros((n, 6))

    # PettingZoo wants the same space object every call (its seeding relies on it).
    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_spaces[agent]

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_spaces[agent]

    def _observe(self):
        state = self.fleet.estimate
        y = self.fleet.estimated_outputs
        h = self.formation.offsets(self.t)
        r = np.asarray(self.formation.reference(self.t))
        obs = {}
        for i, a in enumerate(self.agents):
            i = self._index[a]
            o = np.zeros(self.obs_dim)
            o[0:12] = state[i, 0:12]
            o[12:18] = h[i]
            o[18:24] = self.pinning[i] * r
            o[24] = self.pinning[i]
            for k, (j, w) in enumerate(self.neighbours[i]):
                base = 25 + 7 * k
                o[base : base + 6] = y[j] - h[j]
                o[base + 6] = w
            if self.action_mode == "residual":
                o[-6:] = self._baseline[i]
            obs[a] = o
        return obs

    def baseline_actions(self):
        """The actions that fly the law (19) at this tick: its setpoints (setpoint mode) or
        zeros (residual mode)."""
        if self.action_mode == "setpoint":
            return {a: self._baseline[self._index[a]].copy() for a in self.agents}
        return {a: np.zeros(6) for a in self.agents}

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
        noise = self._np_random.uniform(-self.init_noise_m, self.init_noise_m, size=(self.n, 3))
        fleet_seed = int(self._np_random.integers(0, 2**32))
        self.fleet.reset(positions=self.start_positions + noise, seed=fleet_seed)
        self.formation.reset()
        self.t = 0.0
        self.cycles = 0
        self.agents = self.possible_agents[:]
        self._baseline = self.formation.step(self.fleet.estimated_outputs, self.t)
        obs = self._observe()
        infos = {a: {"t": self.t, "phase": self.formation.phase_at(self.t)} for a in self.agents}
        return obs, infos

    def step(self, actions):
        if not self.agents:
            raise RuntimeError("step() after the episode ended: call reset()")
        u = np.empty((self.n, 6))
        for a in self.agents:
            if a not in actions:
                raise ValueError(f"actions: no action for {a}")
            act = np.asarray(actions[a], dtype=np.float64)
            if act.shape != (6,):
                raise ValueError(f"actions[{a!r}]: expected shape (6,), got {act.shape}")
            if not np.all(np.isfinite(act)):
                raise ValueError(f"actions[{a!r}] = {act}: every entry must be finite")
            i = self._index[a]
            u[i] = act if self.action_mode == "setpoint" else self._baseline[i] + self.residual_scale * act
        self.fleet.step(u, steps=self.substeps)
        self.cycles += 1
        self.t = self.cycles * self.control_dt

        p = self.fleet.state[:, 0:3]
        targets = self.formation.targets(self.t)[:, 0:3]
        err = np.linalg.norm(p - targets, axis=1)
        diff = p[:, None, :] - p[None, :, :]
        dist = np.linalg.norm(diff, axis=2) + np.diag(np.full(self.n, np.inf))
        short = np.clip(self.min_separation_m - dist, 0.0, None)
        effort = np.sum((self.fleet.wrench - self._hover_wrench) ** 2, axis=1) / self._mg**2
        w = self.reward_weights
        reward = -(w["error"] * err**2 + w["separation"] * np.sum(short**2, axis=1) + w["effort"] * effort)

        failed = bool(np.any(self.fleet.on_ground) or np.any(~np.isfinite(p)) or np.any(err > ARENA_M))
        truncated = self.cycles >= self.max_cycles
        min_sep = float(np.min(dist)) if self.n > 1 else float("inf")
        self._baseline = self.formation.step(self.fleet.estimated_outputs, self.t) if not failed else self._baseline
        obs = self._observe()
        phase = self.formation.phase_at(self.t)
        rewards = {a: float(reward[self._index[a]]) for a in self.agents}
        terms = {a: failed for a in self.agents}
        truncs = {a: truncated and not failed for a in self.agents}
        infos = {
            a: {"t": self.t, "phase": phase, "error_m": float(err[self._index[a]]), "min_separation_m": min_sep}
            for a in self.agents
        }
        if failed or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def render(self):
        return None

    def close(self):
        pass


def parallel_env(**kwargs) -> FormationEnv:
    """The ParallelEnv (see the module docstring for the arguments)."""
    return FormationEnv(**kwargs)


def env(**kwargs):
    """The same environment as an AEC env (PettingZoo's parallel_to_aec)."""
    return parallel_to_aec(parallel_env(**kwargs))


raw_env = FormationEnv
