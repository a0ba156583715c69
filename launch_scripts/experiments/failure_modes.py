"""Replays a run's checkpoint greedily in-process (DirectEnv, no ROS) on the held-out arenas and
says how each episode ended (failures.py: reached, pushing, turning, pinned, wandering)
and how many of its steps left the robot stuck (sar_agent.task.stalled).

    .venv/bin/python -m launch_scripts.experiments.failure_modes runs/strong            # 40 arenas of seed 1000000
    .venv/bin/python -m launch_scripts.experiments.failure_modes runs/strong --episodes 100

In-process replays of a policy can differ from its evaluation through ROS in a few arenas (the
cmd_vel round trip is a few ulps off and contacts amplify it; README, Limitations).
"""

from __future__ import annotations

import sys

from launch_scripts.experiments.failures import REACHED, count_modes
from launch_scripts.experiments.replays import checkpoint_parser, replay_episode
from sar_agent.envs import DirectEnv
from sar_agent.presets import make_config
from sar_agent.trainer import CHECKPOINT_NAME, learner_from_checkpoint


def main(argv: list[str]) -> int:
    args = checkpoint_parser(__doc__, episodes=40).parse_args(argv)
    learner = learner_from_checkpoint(args.run / CHECKPOINT_NAME, make_config("paper"))
    env = DirectEnv()
    modes, total_steps, total_stalled = [], 0, 0
    try:
        for index in range(args.episodes):
            replay = replay_episode(env, learner, args.eval_seed, index)
            modes.append(replay.mode)
            total_steps, total_stalled = total_steps + replay.steps, total_stalled + replay.stalled_steps
            print(f"arena {index:3d}: {replay.mode:9s} steps {replay.steps:3d} stalled {replay.stalled_steps:3d} "
                  f"final distance {replay.final_distance:.2f} m")
    finally:
        env.close()
    counts = count_modes(modes)
    print(f"{args.run} (preset {learner.cfg.preset}, gamma {learner.cfg.gamma:g}), {args.episodes} arenas of seed "
          f"{args.eval_seed}: " + ", ".join(f"{mode} {n}" for mode, n in counts.items()))
    print(f"success rate {counts[REACHED] / max(1, args.episodes):.1%}; stalled steps {total_stalled} of "
          f"{total_steps} ({total_stalled / max(1, total_steps):.1%})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
