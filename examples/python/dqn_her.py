"""A short DQN with hindsight relabelling, written in PyTorch over the `higher` bindings: numpy
from the env, torch for the network, no C++ learner. The default task is region goals with two
blocks ("push the red block to the front-left corner").

Hindsight: a stored transition (s, a, s') at step t gets, with probability 0.8, a new
instruction: one of the task's kind that the oracle says is true at a later state of the
episode and was not at s (oracle_describe), in the env's tokens (encode). Its reward is the
env's own compute_reward on (s0, s') for that instruction, batched over the minibatch.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/dqn_her.py --steps 20000 --seed 0

prints one JSON line per evaluation, the last the final held-out success.
"""
import argparse
import json
import random
import time

import numpy as np
import torch

import higher

REGIONS = ['env.task_weights={"relation": 0, "region": 1, "near": 0}']


class QNetwork(torch.nn.Module):
    """Q(s, instruction) per block slot: each slot's own features (position, colour, the pusher
    from it), whether the instruction names its colour (the code's score for that colour), and
    the instruction's code (the sum of its token embeddings) through one MLP that scores the
    slot's 8 pushes."""

    def __init__(self, vocab_size, hidden=128, directions=8):
        super().__init__()
        self.embedding = torch.nn.EmbeddingBag(vocab_size, 64, mode="sum", padding_idx=0)
        self.named = torch.nn.Linear(64, 5)  # a score per palette colour: is it the one named
        self.net = torch.nn.Sequential(torch.nn.Linear(7 + 2 + 1 + 64, hidden), torch.nn.ReLU(),
                                       torch.nn.Linear(hidden, hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, directions))

    def forward(self, observations, tokens):
        batch, blocks = observations.shape[0], (observations.shape[1] - 2) // 7
        slots = observations[:, :7 * blocks].view(batch, blocks, 7)
        positions, pusher = slots[..., :2], observations[:, 7 * blocks:].unsqueeze(1)
        code = self.embedding(tokens)
        named = (slots[..., 2:] * self.named(code).unsqueeze(1)).sum(2, keepdim=True)  # [batch, blocks, 1]
        # Positions are metres within +-0.4: scaled to about +-1, as the C++ network does.
        x = torch.cat([positions * 4, slots[..., 2:], (pusher - positions) * 4, named,
                       code.unsqueeze(1).expand(-1, blocks, -1)], 2)
        return self.net(x).reshape(batch, -1)  # action = slot * 8 + direction


def evaluate(env, q, episodes, seed):
    successes = 0
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        for _ in range(env.env_config["max_steps"]):
            with torch.no_grad():
                values = q(torch.from_numpy(obs["observation"][None]), torch.from_numpy(obs["desired_goal"][None]).long())
            obs, _, terminated, truncated, _ = env.step(int(values.argmax()))
            if terminated or truncated:
                break
        successes += terminated
    return successes / episodes


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--blocks", type=int, default=2)
    parser.add_argument("--eval-every", type=int, default=5000)
    parser.add_argument("--eval-episodes", type=int, default=100)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    rng = random.Random(args.seed)
    env = higher.BlockWorld(blocks=args.blocks, overrides=REGIONS, seed=args.seed * 100000)
    probe = higher.BlockWorld(blocks=args.blocks, overrides=REGIONS)  # evaluation, apart from training's scenes
    heldout = higher.BlockWorld(blocks=args.blocks, overrides=REGIONS, heldout=True)
    size, actions = env.env_config["observation_size"], env.action_space.n
    vocab = 128
    q = QNetwork(vocab)
    target = QNetwork(vocab)
    target.load_state_dict(q.state_dict())
    optimizer = torch.optim.Adam(q.parameters(), lr=5e-4)
    gamma, batch_size = 0.5, 128  # the C++ agent's defaults (agent/config.h)

    episodes = []  # each: starts, states (T+1, D), actions (T), tokens, the oracle's hindsight goals per state
    obs, _ = env.reset()
    states, taken = [obs["observation"]], []
    start_time = time.time()
    for step in range(1, args.steps + 1):
        epsilon = max(0.1, 1.0 - step / (0.5 * args.steps))
        if rng.random() < epsilon:
            action = rng.randrange(actions)
        else:
            with torch.no_grad():
                action = int(q(torch.from_numpy(obs["observation"][None]), torch.from_numpy(obs["desired_goal"][None]).long()).argmax())
        obs, _, terminated, truncated, info = env.step(action)
        states.append(obs["observation"])
        taken.append(action)
        if terminated or truncated:
            s = np.stack(states)
            # What the oracle says is true at each state, of the task's own kind (region goals
            # for region tasks): a goal achieved between t and k is true at k and not at t.
            kind = info["goal"].split(":")[0]
            later = [{t["goal"]: t["instruction"] for t in env.oracle_describe(s[k], s[k]) if t["goal"].startswith(kind)}
                     for k in range(len(s))]
            episodes.append((s, np.array(taken), obs["desired_goal"].copy(), later))
            obs, _ = env.reset()
            states, taken = [obs["observation"]], []

        if len(episodes) >= 10:
            # A minibatch of transitions, most with a hindsight instruction of a later state.
            rows_s, rows_next, rows_a, rows_goal, rows_achieved = [], [], [], [], []
            for _ in range(batch_size):
                s, a, tokens, later = episodes[rng.randrange(len(episodes))]
                t = rng.randrange(len(a))
                if rng.random() < 0.8:
                    k = rng.randrange(t + 1, len(s))  # "future": a later state of the episode
                    achieved = sorted(set(later[k]) - set(later[t]))
                    if achieved:
                        tokens = env.encode(later[k][rng.choice(achieved)])
                rows_s.append(s[t])
                rows_next.append(s[t + 1])
                rows_a.append(a[t])
                rows_goal.append(tokens)
                rows_achieved.append(np.concatenate([s[0], s[t + 1]]))
            goals = np.stack(rows_goal)
            # The instruction holds at s': reward 1, and the episode (under that goal) ends there.
            rewards = env.compute_reward(np.stack(rows_achieved), goals, {})
            done = torch.from_numpy(rewards)
            observations = torch.from_numpy(np.stack(rows_s))
            next_observations = torch.from_numpy(np.stack(rows_next))
            tokens = torch.from_numpy(goals).long()
            with torch.no_grad():
                next_q = target(next_observations, tokens).max(1).values
                targets = torch.from_numpy(rewards) + gamma * (1 - done) * next_q
            chosen = q(observations, tokens).gather(1, torch.tensor(rows_a)[:, None]).squeeze(1)
            loss = torch.nn.functional.smooth_l1_loss(chosen, targets)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            with torch.no_grad():
                for p, tp in zip(q.parameters(), target.parameters()):
                    tp.mul_(0.99).add_(p, alpha=0.01)

        if step % args.eval_every == 0 or step == args.steps:
            print(json.dumps({"env_steps": step, "episodes": len(episodes),
                              "success_train": evaluate(probe, q, args.eval_episodes, 10**9),
                              "success_heldout": evaluate(heldout, q, args.eval_episodes, 2 * 10**9),
                              "wall_s": round(time.time() - start_time, 1)}), flush=True)


if __name__ == "__main__":
    main()
