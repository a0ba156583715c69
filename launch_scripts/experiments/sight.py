"""How a greedy policy's failures end, and whether it had the victim in sight: replays a run's
checkpoint greedily in-process (DirectEnv, no ROS) on held-out arenas of a layout and, at every step,
asks the true map whether the victim was in sight (sar_agent.search_teacher: the camera's field of
view, within 1.5 m, no box on the line); each episode's ending is sorted as failures.py sorts it
(reached, pushing, turning, pinned, wandering).

    .venv/bin/python -m launch_scripts.experiments.sight runs/deploy_seed2 --layout anywhere

Prints per arena the ending, the first step the victim was in sight and for how many steps, and
how close the robot came; then per ending how many episodes had the victim in sight at all.
"""

from __future__ import annotations

import sys
from collections import Counter

from launch_scripts.experiments.failures import classify_episode
from launch_scripts.experiments.replays import checkpoint_parser
from sar_agent.envs import DirectEnv
from sar_agent.presets import make_config
from sar_agent.search_teacher import SearchTeacher
from sar_agent.trainer import CHECKPOINT_NAME, EVAL_STEP_LIMIT, FrameStack, learner_from_checkpoint
from sar_sim.arena import generate_arena
from sar_sim.config import ArenaConfig


def main(argv: list[str]) -> int:
    parser = checkpoint_parser(__doc__, episodes=40)
    parser.add_argument("--layout", default="anywhere")
    args = parser.parse_args(argv)
    learner = learner_from_checkpoint(args.run / CHECKPOINT_NAME, make_config("paper"))
    sight = SearchTeacher()
    env = DirectEnv()
    endings: Counter[tuple[str, bool]] = Counter()
    try:
        for index in range(args.episodes):
            obs, info = env.reset(options={"arena_seed": args.eval_seed, "arena_index": index,
                                           "max_steps": EVAL_STEP_LIMIT, "layout": args.layout})
            sight.reset(generate_arena(ArenaConfig(), args.eval_seed, index, args.layout))
            frames = FrameStack(learner.cfg.frame_stack)
            observation, first_seen, in_sight, closest = frames.reset(obs), None, 0, info["distance"]
            actions: list[int] = []
            positions: list[tuple[float, float]] = []
            terminated = truncated = False
            while not (terminated or truncated):
                if sight.victim_in_sight(info["pose"]):
                    in_sight += 1
                    first_seen = len(actions) if first_seen is None else first_seen
                action, _ = learner.act(observation, 0.0, first=not actions)
                obs, _, terminated, truncated, info = env.step(action)
                observation = frames.push(obs)
                actions.append(action)
                positions.append(info["pose"][:2])
                closest = min(closest, info["distance"])
            ending = classify_episode(bool(info["success"]), actions, positions)
            endings[ending, first_seen is not None] += 1
            print(f"arena {index:3d}: {ending:9s} steps {len(actions):3d}; victim in sight from step {first_seen} "
                  f"({in_sight} steps); closest {closest:.2f} m", flush=True)
    finally:
        env.close()
    print(f"{args.run}, layout {args.layout or 'paper'}, {args.episodes} arenas of seed {args.eval_seed}:")
    for (ending, seen), count in sorted(endings.items()):
        print(f"  {ending:9s} {count:3d} episodes, victim in sight at some step: {'yes' if seen else 'no'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
