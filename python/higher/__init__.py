"""The block world of `higher` from Python: a goal-conditioned env, its oracle, the learned
instruction generator, trained agents and datasets.

The env follows Gymnasium-Robotics' GoalEnv convention without importing Gymnasium:
observations are dicts {"observation", "achieved_goal", "desired_goal"}, `step` returns
(obs, reward, terminated, truncated, info) with info["is_success"], and `compute_reward` is
batched. The desired goal is an instruction (padded token ids of the env's tokenizer) and the
achieved goal a state (the episode's start and the state now, side by side), so they are not one
space: new desired goals for hindsight come from a state through `oracle_describe` (or a
`Generator`) and `encode`. SB3's HerReplayBuffer assumes one space and does not apply as it is.

Arrays from `VecBlockWorld` are views of buffers that its next step overwrites; `.copy()` what
you keep. `BlockWorld` returns fresh arrays.
"""
import os

import numpy as np

from . import _higher
from ._paths import SOURCE_DIR as _SOURCE_DIR

__all__ = ["BlockWorld", "VecBlockWorld", "Agent", "Generator", "Box", "Discrete", "read_episodes"]


class Box:
    """A Gymnasium-style Box: low, high, shape and dtype."""

    def __init__(self, low, high, shape, dtype):
        self.low, self.high, self.shape, self.dtype = low, high, tuple(shape), np.dtype(dtype)

    def contains(self, x):
        x = np.asarray(x)
        return x.shape == self.shape and np.all(x >= self.low) and np.all(x <= self.high)

    def __repr__(self):
        return f"Box({self.low}, {self.high}, {self.shape}, {self.dtype})"


class Discrete:
    """A Gymnasium-style Discrete: n integers from start."""

    def __init__(self, n, start=0):
        self.n, self.start, self.dtype = n, start, np.dtype(np.int64)

    def contains(self, x):
        return int(x) == x and self.start <= x < self.start + self.n

    def __repr__(self):
        return f"Discrete({self.n})"


def _require_path(path, what):
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such {what}")


def _spec(config, overrides, blocks, run):
    if config:
        _require_path(config, "config file")
    if run:
        _require_path(run, "run or model directory")
    return _higher.WorldSpec(config or "", list(overrides or []), int(blocks or 0), run or "")


def _spaces(env, max_length):
    size = env["observation_size"]
    observation = Box(-np.inf, np.inf, (size,), np.float32)
    return (
        Discrete(env["num_actions"]),
        {
            "observation": observation,
            "achieved_goal": Box(-np.inf, np.inf, (2 * size,), np.float32),
            "desired_goal": Box(0, np.iinfo(np.int32).max, (max_length,), np.int32),
        },
    )


class BlockWorld:
    """One world. config: a JSON config file (default: the project's defaults); overrides:
    "section.key=value" strings as `--set` takes; blocks: the block count; seed: the first
    reset's. The instruction is a training phrasing of the task the scene seed draws;
    `set_instruction(text)` gives your own."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, config=None, seed=None, blocks=None, overrides=None, heldout=False, _run=None):
        self._spec = _spec(config, overrides, blocks, _run)
        self._world = _higher.World(self._spec, bool(heldout))
        self.env_config = self._spec.env
        self.action_space, spaces = _spaces(self.env_config, self._spec.max_length)
        self.observation_space = spaces
        self._next_seed = 0 if seed is None else int(seed)
        self._start = None
        self._last = None

    @classmethod
    def from_run(cls, run, blocks=None, **kwargs):
        """The world of a run or exported model, with its tokenizer: an agent reads what it was
        trained on."""
        return cls(blocks=blocks, _run=run, **kwargs)

    def _obs(self, observation, tokens):
        return {
            "observation": observation,
            "achieved_goal": np.concatenate([self._start, observation]),
            "desired_goal": tokens,
        }

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._next_seed = int(seed)
        info = self._world.reset(self._next_seed)
        self._next_seed += 1
        if options and "instruction" in options:
            info = self._world.set_instruction(options["instruction"])
        self._start = info["start"]
        self._tokens = info["tokens"]
        self._info = {"instruction": info["instruction"], "goal": info["goal"]}
        return self._obs(info["observation"], self._tokens), dict(self._info, is_success=False)

    def set_instruction(self, text):
        info = self._world.set_instruction(text)
        self._tokens = info["tokens"]
        self._info = {"instruction": info["instruction"], "goal": info["goal"]}
        return self._obs(info["observation"], self._tokens)

    def step(self, action):
        if self._start is None:
            raise RuntimeError("step before reset")
        if isinstance(action, (bool, np.bool_)) or not float(action).is_integer():
            raise ValueError(f"action {action!r}: expected an integer push (block slot x 8 + direction)")
        observation, reward, terminated, truncated = self._world.step(int(action))
        info = dict(self._info, is_success=bool(terminated))
        return self._obs(observation, self._tokens), float(reward), bool(terminated), bool(truncated), info

    def compute_reward(self, achieved_goal, desired_goal, info=None):
        """1.0 where the instruction (desired_goal's ids) holds at the state (achieved_goal's
        second half), else 0.0; arrays of N rows give N rewards, one row a number."""
        rewards = self._world.compute_reward(np.asarray(achieved_goal, np.float32), np.asarray(desired_goal))
        return rewards if np.ndim(achieved_goal) == 2 else float(rewards[0])

    def encode(self, text):
        """The instruction's padded token ids, as desired_goal holds them."""
        return self._spec.encode(text)

    def decode(self, ids):
        return self._spec.decode(np.asarray(ids))

    def oracle_describe(self, start, state):
        """Every statement true at `state`: dicts of goal, statement, instruction and achieved
        (false at `start`)."""
        return self._spec.oracle_describe(np.asarray(start, np.float32), np.asarray(state, np.float32))

    def oracle_check(self, instruction, state):
        """Whether the instruction holds at the state; ValueError when it does not parse."""
        return self._spec.oracle_check(instruction, np.asarray(state, np.float32))

    def render(self, width=320, height=240):
        return self._world.render(width, height)

    def close(self):
        self._world = None


class VecBlockWorld:
    """n worlds stepped in C++ together, each reset as its episode ends (its last observation
    then in `final_observation`). step's arrays are views the next step overwrites."""

    def __init__(self, n, config=None, seed=0, blocks=None, overrides=None, threads=0, _run=None):
        self._spec = _spec(config, overrides, blocks, _run)
        self._vec = _higher.VecWorld(self._spec, int(n), int(seed), int(threads))
        self.num_envs = int(n)
        self.env_config = self._spec.env
        self.single_action_space, self.single_observation_space = _spaces(self.env_config, self._spec.max_length)

    def _obs(self):
        observations, starts, tokens = self._vec.arrays()
        return {"observation": observations, "achieved_goal": np.concatenate([starts, observations], 1),
                "desired_goal": tokens}

    def reset(self, seed=None, options=None):
        return self._obs(), {"instruction": self._vec.instructions()}

    def step(self, actions):
        observations, rewards, terminated, truncated, finals = self._vec.step(np.asarray(actions))
        info = {"is_success": terminated.copy(), "final_observation": finals, "instruction": self._vec.instructions()}
        return self._obs(), rewards, terminated, truncated, info

    def close(self):
        self._vec = None


class Agent:
    """A trained agent: a run directory, an exported model (e.g. models/default) or a
    checkpoint. act and q_values take N observations and N instructions' ids (a BlockWorld's
    "observation" and "desired_goal"), or one of each."""

    def __init__(self, agent):
        self._agent = agent
        self.env_config = agent.env

    @classmethod
    def load(cls, path, blocks=None):
        _require_path(path, "run or model directory")
        return cls(_higher.Agent(path, int(blocks or 0)))

    @staticmethod
    def _args(obs, tokens):
        if isinstance(obs, dict):
            obs, tokens = obs["observation"], obs["desired_goal"] if tokens is None else tokens
        return np.asarray(obs, np.float32), np.asarray(tokens)

    def act(self, obs, tokens=None):
        actions = self._agent.act(*self._args(obs, tokens))
        return actions if np.ndim(self._args(obs, tokens)[0]) == 2 else int(actions[0])

    def q_values(self, obs, tokens=None):
        return self._agent.q_values(*self._args(obs, tokens))


class Generator:
    """The learned instruction generator of a generator or run directory."""

    def __init__(self, generator):
        self._generator = generator

    @classmethod
    def load(cls, path, blocks=3, max_length=24):
        _require_path(path, "generator directory")
        return cls(_higher.Generator(path, int(blocks), int(max_length)))

    def describe(self, start, state, k=4):
        """The k best descriptions of what changed from start to state: (text, probability)."""
        return self._generator.describe(np.asarray(start, np.float32), np.asarray(state, np.float32), int(k))


def read_episodes(path):
    """A dataset's episodes (JSONL records) as dicts of numpy arrays; a bad line raises
    ValueError naming FILE:LINE."""
    _require_path(path, "dataset file")
    yield from _higher.read_episodes(path)


def default_model():
    """The shipped agent's directory, models/default, in this checkout."""
    return os.path.join(_SOURCE_DIR, "models", "default")
