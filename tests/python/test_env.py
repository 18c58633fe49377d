"""The Python module's contract: the GoalEnv API, agreement with the C++ world, the oracle, the
shipped agent, datasets and errors. Run by ctest with PYTHONPATH=build/python."""
import os
import subprocess
import tempfile

import numpy as np
import pytest

import higher

HIGHER_BINARY = os.environ.get("HIGHER_BINARY", "")


def test_reset_and_step_follow_the_goal_env_convention():
    env = higher.BlockWorld(seed=5)
    obs, info = env.reset()
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    size = env.env_config["observation_size"]
    assert obs["observation"].shape == (size,) and obs["observation"].dtype == np.float32
    assert obs["achieved_goal"].shape == (2 * size,)
    assert obs["desired_goal"].dtype == np.int32
    assert env.observation_space["desired_goal"].contains(obs["desired_goal"])
    assert env.action_space.n == 3 * 8
    assert info["is_success"] is False and info["instruction"] and info["goal"]
    assert env.decode(obs["desired_goal"]) == info["instruction"]
    for step in range(env.env_config["max_steps"]):
        obs, reward, terminated, truncated, info = env.step(step % env.action_space.n)
        assert isinstance(reward, float) and info["is_success"] == terminated
        if terminated or truncated:
            break
    assert terminated or truncated
    image = env.render(160, 120)
    assert image.shape == (120, 160, 3) and image.dtype == np.uint8 and image.std() > 0
    # The same seed gives the same scene and instruction.
    again, again_info = env.reset(seed=5)
    first, first_info = higher.BlockWorld(seed=5).reset()
    assert np.array_equal(again["observation"], first["observation"]) and again_info == first_info


def test_compute_reward_is_batched_and_equals_the_steps_reward():
    env = higher.BlockWorld(blocks=2, overrides=['env.task_weights={"relation": 0, "region": 1, "near": 0}'])
    achieved, desired, rewards = [], [], []
    rng = np.random.default_rng(0)
    for episode in range(30):
        obs, _ = env.reset(seed=episode)
        done = False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
            achieved.append(obs["achieved_goal"])
            desired.append(obs["desired_goal"])
            rewards.append(reward)
            done = terminated or truncated
    batch = env.compute_reward(np.stack(achieved), np.stack(desired), {})
    assert batch.shape == (len(rewards),)
    assert np.array_equal(batch, np.array(rewards, np.float32))
    assert sum(rewards) > 0  # some episodes succeeded, so the check is not all zeros
    assert env.compute_reward(achieved[0], desired[0], {}) == rewards[0]


def test_a_python_rollout_is_the_cpp_worlds_rollout(tmp_path):
    """The CLI's scripted expert's episodes (seed, pushes, states), replayed in Python from the
    same seeds and pushes: the same observations float for float, the same success."""
    if not HIGHER_BINARY:
        pytest.skip("HIGHER_BINARY not set")
    path = tmp_path / "expert.jsonl"
    subprocess.run([HIGHER_BINARY, "data", "generate", "--episodes", "8", "--policy", "expert", "--seed", "4",
                    "--out", str(path)], check=True, capture_output=True)
    env = higher.BlockWorld()
    successes = 0
    for episode in higher.read_episodes(str(path)):
        obs, info = env.reset(seed=episode["seed"])
        assert np.array_equal(obs["observation"], episode["states"][0])
        assert info["instruction"] == episode["instruction"]
        for t, action in enumerate(episode["actions"]):
            obs, reward, terminated, truncated, info = env.step(int(action))
            assert np.array_equal(obs["observation"], episode["states"][t + 1]), t
        assert terminated == episode["success"]
        successes += terminated
    assert successes >= 6  # the expert's episodes mostly succeed: rewards of 1 are compared too


def test_the_generator_describes_what_changed():
    generator = higher.Generator.load(os.path.join(higher._SOURCE_DIR, "models", "relation_generator"))
    env = higher.BlockWorld(seed=2)
    obs, _ = env.reset()
    start = obs["observation"]
    for action in range(0, 24, 5):
        obs, *_ = env.step(action)
    described = generator.describe(start, obs["observation"], k=3)
    assert len(described) == 3
    assert all(isinstance(text, str) and 0 <= p <= 1 for text, p in described)
    assert described[0][1] >= described[1][1] >= described[2][1]
    with pytest.raises(ValueError, match="start"):
        generator.describe(np.zeros(5, np.float32), obs["observation"])
    with pytest.raises(FileNotFoundError):
        higher.Generator.load("/nonexistent/generator")


def test_the_vector_world_steps_as_single_worlds_and_resets_itself():
    vec = higher.VecBlockWorld(4, seed=3)
    obs, info = vec.reset()
    assert obs["observation"].shape == (4, vec.env_config["observation_size"])
    assert len(info["instruction"]) == 4
    ends = 0
    for step in range(25):
        obs, rewards, terminated, truncated, info = vec.step(np.full(4, step % 24))
        assert rewards.shape == (4,) and terminated.dtype == bool
        ends += int(np.sum(terminated | truncated))
    assert ends >= 4  # every world ended an episode (10 steps at most) and went on


def test_the_oracle_describes_and_checks():
    env = higher.BlockWorld(seed=1)
    obs, info = env.reset()
    state = obs["observation"]
    truths = env.oracle_describe(state, state)
    assert truths and not any(t["achieved"] for t in truths)
    for truth in truths[:5]:
        assert env.oracle_check(truth["instruction"], state)
    with pytest.raises(ValueError, match="cannot parse"):
        env.oracle_check("fly to the moon", state)


def test_the_shipped_agent_acts_and_follows_a_command():
    model = higher.default_model()
    agent = higher.Agent.load(model)
    env = higher.BlockWorld.from_run(model)
    successes = 0
    for seed in range(10):
        obs, info = env.reset(seed=100 + seed)
        for _ in range(env.env_config["max_steps"]):
            obs, reward, terminated, truncated, info = env.step(agent.act(obs))
            if terminated or truncated:
                break
        successes += terminated
    assert successes >= 7  # the shipped agent reaches 0.97 on training goals
    q = agent.q_values(np.stack([obs["observation"]] * 3), np.stack([obs["desired_goal"]] * 3))
    assert q.shape == (3, 24)
    assert list(agent.act(np.stack([obs["observation"]] * 3), np.stack([obs["desired_goal"]] * 3))) == [int(np.argmax(q[0]))] * 3
    # The same weights on 5 blocks.
    five = higher.Agent.load(model, blocks=5)
    env5 = higher.BlockWorld.from_run(model, blocks=5)
    obs5, _ = env5.reset(seed=3)
    assert 0 <= five.act(obs5) < 40


def test_datasets_read_as_arrays_and_a_bad_line_is_named(tmp_path):
    path = tmp_path / "episodes.jsonl"
    if not HIGHER_BINARY:
        pytest.skip("HIGHER_BINARY not set")
    subprocess.run([HIGHER_BINARY, "data", "generate", "--episodes", "3", "--out", str(path)], check=True,
                   capture_output=True)
    episodes = list(higher.read_episodes(str(path)))
    assert len(episodes) == 3
    assert episodes[0]["states"].shape == (len(episodes[0]["actions"]) + 1, 23)
    with open(path, "a") as f:
        f.write("{not json\n")
    with pytest.raises(ValueError, match="episodes.jsonl:4"):
        list(higher.read_episodes(str(path)))


def test_bad_input_raises_the_clis_message_and_never_crashes():
    env = higher.BlockWorld()
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="outside 0..23"):
        env.step(99)
    with pytest.raises(ValueError):
        env.step(1.5)
    with pytest.raises(ValueError, match="achieved_goal"):
        env.compute_reward(np.zeros(3, np.float32), obs["desired_goal"])
    with pytest.raises(ValueError, match="env.num_blocks"):
        higher.BlockWorld(blocks=9)
    with pytest.raises(ValueError, match="env.max_steps"):
        higher.BlockWorld(overrides=["env.max_steps=0"])
    with pytest.raises(FileNotFoundError):
        higher.Agent.load("/nonexistent/model")
    with pytest.raises(ValueError, match="cannot parse"):
        env.set_instruction("dance")
    with tempfile.TemporaryDirectory() as d:
        with open(os.path.join(d, "checkpoint.bin"), "wb") as f:
            f.write(b"HIGHER" + b"\0" * 10)
        with pytest.raises(ValueError):
            higher.Agent.load(d)
    # Random arrays and strings at every entry point: exceptions, never a crash.
    rng = np.random.default_rng(1)
    agent = higher.Agent.load(higher.default_model())
    for trial in range(200):
        shape = tuple(int(s) for s in rng.integers(0, 50, size=int(rng.integers(1, 3))))
        junk = rng.normal(size=shape).astype(rng.choice([np.float32, np.float64, np.int64]))
        text = "".join(chr(int(c)) for c in rng.integers(1, 0x2FF, size=int(rng.integers(0, 40))))
        for call in (lambda: env.compute_reward(junk, junk), lambda: env.oracle_describe(junk, junk),
                     lambda: env.oracle_check(text, junk), lambda: env.set_instruction(text),
                     lambda: agent.act(junk, junk), lambda: agent.q_values(junk, junk), lambda: env.decode(junk),
                     lambda: env.step(int(rng.integers(-5, 40)))):
            try:
                call()
            except (ValueError, TypeError, RuntimeError):
                pass


def test_the_example_dqn_runs(tmp_path):
    """A smoke test of examples/python/dqn_her.py on a short budget (its learning figure is a
    benchmark: docs/python.md)."""
    import sys

    example = os.path.join(higher._SOURCE_DIR, "examples", "python", "dqn_her.py")
    out = subprocess.run([sys.executable, example, "--steps", "600", "--eval-every", "600", "--eval-episodes", "5"],
                         capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert out.returncode == 0, out.stderr
    import json

    last = json.loads(out.stdout.strip().splitlines()[-1])
    assert last["env_steps"] == 600 and 0 <= last["success_heldout"] <= 1


def test_the_follow_command_example_runs():
    import sys

    example = os.path.join(higher._SOURCE_DIR, "examples", "python", "follow_command.py")
    out = subprocess.run([sys.executable, example, "push the red block to the centre"], capture_output=True, text=True,
                         timeout=120, env=dict(os.environ))
    assert out.returncode == 0, out.stderr
    assert "the oracle says" in out.stdout
