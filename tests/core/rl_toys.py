"""Toy gymnasium environments with the observation layout of `padai.learning.env.PadaiEnv`,
for the PPO tests (and SPS measurements) without the simulator.

- `ChainEnv`: a deterministic chain (reward 1 a step, terminates after `length` steps,
  truncated by a time limit), whose discounted returns are known in closed form.
- `FakeDriveEnv`: a 1-D drive to a goal past an occluded crossing, cheap to step: speed up to
  progress, slow down near the crossing while a crossing car may be there; it fills the same
  Dict keys with polylines that depend on the state, and reports `outcome` and `risky`.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

F, E = 9, 5


def dict_space(p: int, v: int) -> spaces.Dict:
    """The vector observation space of PadaiEnv with P = p, V = v."""
    return spaces.Dict({
        'vectors': spaces.Box(-np.inf, np.inf, (p, v, F), np.float32),
        'vector_mask': spaces.Box(0, 1, (p, v), np.bool_),
        'polyline_type': spaces.Box(0, 4, (p,), np.int64),
        'polyline_mask': spaces.Box(0, 1, (p,), np.bool_),
        'ego_state': spaces.Box(-np.inf, np.inf, (E,), np.float32),
    })


def empty_obs(space: spaces.Dict) -> dict[str, np.ndarray]:
    return {k: np.zeros(s.shape, s.dtype) for k, s in space.spaces.items()}


class ChainEnv(gym.Env):
    """Position k = 0, 1, ...; every step gives reward 1 and moves on; terminates on reaching
    `length`, truncated after `time_limit` steps. ego_state[0] = k (a value function can read
    the position from it)."""

    def __init__(self, length: int = 5, time_limit: int = 100, p: int = 2, v: int = 2):
        self.length, self.time_limit = length, time_limit
        self.observation_space = dict_space(p, v)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.k = 0

    def _obs(self) -> dict[str, np.ndarray]:
        obs = empty_obs(self.observation_space)
        obs['ego_state'][0] = self.k
        obs['vectors'][0, 0, :] = self.k
        obs['vector_mask'][0, 0] = obs['polyline_mask'][0] = True
        obs['polyline_type'][0] = 2
        return obs

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        return self._obs(), {}

    def step(self, action):
        self.k += 1
        terminated = self.k >= self.length
        truncated = not terminated and self.k >= self.time_limit
        outcome = 'success' if terminated else ('timeout' if truncated else None)
        info = {'risky': False} if outcome is None else {'risky': False, 'outcome': outcome}
        return self._obs(), 1.0, terminated, truncated, info


class FakeDriveEnv(gym.Env):
    """Drive 80 m to a goal past a crossing at 50 m. A crossing car is there with probability
    1/2, from a random time, and seen only within 20 m of the crossing. Action[0] in [-1, 1]
    sets the speed for the next 1 s (0 to 12 m/s); passing the crossing above 4 m/s while the
    car is there collides, above 8 m/s when seen is risky."""

    def __init__(self, p: int = 8, v: int = 6, time_limit: int = 40):
        self.p, self.v, self.time_limit = p, v, time_limit
        self.observation_space = dict_space(p, v)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.speed, self.t = 0.0, 8.0, 0
        self.car = bool(self.np_random.random() < 0.5)
        self.car_from = int(self.np_random.integers(0, 8))
        return self._obs(), {}

    def _car_there(self) -> bool:
        return self.car and self.t >= self.car_from

    def _obs(self) -> dict[str, np.ndarray]:
        obs = empty_obs(self.observation_space)
        seen = self._car_there() and abs(50.0 - self.x) < 20.0
        sight = min(60.0, max(5.0, 50.0 - self.x)) / 100.0
        rows = [(1, [(0, 0, sight, 0), (sight, 0, sight, 0.05), (sight, 0.05, 0, 0)]),
                (2, [((i - self.x) / 100, 0, (i + 10 - self.x) / 100, 0) for i in range(0, 80, 10)
                     ][:self.v])]
        if seen:
            rows.append((3, [((50 - self.x) / 100, -0.1 + 0.02 * i, (50 - self.x) / 100,
                              -0.08 + 0.02 * i) for i in range(3)]))
        for pi, (kind, vecs) in enumerate(rows[:self.p]):
            for vi, (xs, ys, xe, ye) in enumerate(vecs[:self.v]):
                obs['vectors'][pi, vi] = (xs, ys, xe, ye, 0.0, 1.0, 0.0, 0.0, 1.0)
                obs['vector_mask'][pi, vi] = True
            obs['polyline_type'][pi] = kind
            obs['polyline_mask'][pi] = True
        obs['ego_state'][:] = (self.speed / 15, 0.0, 0.0, 0.0, (80 - self.x) / 200)
        return obs

    def step(self, action):
        a = float(np.clip(action[0], -1, 1))
        self.speed = 6.0 * (a + 1.0)
        before, self.x = self.x, self.x + self.speed
        self.t += 1
        crossing = before < 50.0 <= self.x
        collision = crossing and self._car_there() and self.speed > 4.0
        risky = crossing and self._car_there() and self.speed > 8.0
        reward = 0.0 if risky else (self.x - before) / 80.0
        terminated = collision or self.x >= 80.0
        outcome = None
        if collision:
            reward, outcome = -1.0, 'collision'
        elif self.x >= 80.0:
            reward, outcome = reward + 1.0, 'success'
        truncated = not terminated and self.t >= self.time_limit
        if truncated:
            outcome = 'timeout'
        info = {'risky': risky} if outcome is None else {'risky': risky, 'outcome': outcome}
        return self._obs(), reward, terminated, truncated, info


def make_fake_drive(p: int = 8, v: int = 6) -> FakeDriveEnv:
    """A picklable factory (AsyncVectorEnv with spawn needs one)."""
    return FakeDriveEnv(p, v)
