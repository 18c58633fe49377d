"""The shipped agent follows a command in a fresh scene, and the oracle checks the result.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/follow_command.py "push the red block left of the blue block"
"""
import sys

import higher

command = sys.argv[1] if len(sys.argv) > 1 else "push the red block left of the blue block"
agent = higher.Agent.load(higher.default_model())
env = higher.BlockWorld.from_run(higher.default_model(), seed=1)
while True:  # the first scene with the blocks the command names, where it is not yet true
    obs, _ = env.reset()
    try:
        obs = env.set_instruction(command)
    except ValueError:  # a block it names is not in this scene
        continue
    if not env.oracle_check(command, obs["observation"]):
        break
for step in range(env.env_config["max_steps"]):
    obs, reward, terminated, truncated, info = env.step(agent.act(obs))
    if terminated or truncated:
        break
print(f"{command!r}: {'done' if terminated else 'not done'} after {step + 1} pushes;",
      "the oracle says", env.oracle_check(command, obs["observation"]))
