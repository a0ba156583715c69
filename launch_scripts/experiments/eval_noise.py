"""How much of a greedy success rate do the weights decide? Replays a run's checkpoint greedily
in-process (DirectEnv, no ROS) on the held-out arenas several times: replica 0 exactly, the others
with each commanded wheel speed scaled by a factor from [1 - wheel_noise, 1] (1e-9 by default:
nanometres over an episode, invisible to the camera). Where a replica's outcome differs, chaotic
contacts decided it, not the policy.

    .venv/bin/python -m launch_scripts.experiments.eval_noise runs/paper                  # 40 arenas, 8 replicas
    .venv/bin/python -m launch_scripts.experiments.eval_noise runs/strong --replicas 4 --episodes 100

Prints each replica's success and average steps, per arena how many replicas reached the victim,
the mean over replicas, and the standard error of one greedy rate that the perturbations alone
cause (against the binomial one); with the run's evaluation through ROS (eval_<N>.csv) it also
says in how many arenas that evaluation and the exact replica disagree, and how many of those the
replicas disagree on too. About 1.5 min per replica of 40 arenas on one core.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from launch_scripts.experiments.replays import OutcomeSpread, WheelNoiseEnv, replay_episode
from sar_agent.presets import make_config
from sar_agent.trainer import CHECKPOINT_NAME, EVAL, EVAL_SEED_OFFSET, RunConfig, learner_from_checkpoint

# Replica r, arena i is reset with seed r * SEED_STRIDE + i: every (replica, arena) has its own
# perturbation, reproducible, and a rerun with more replicas or arenas keeps the ones before.
SEED_STRIDE = 1_000_003


def replicate(run: Path, episodes: int, replicas: int, wheel_noise: float,
              eval_seed: int) -> tuple[OutcomeSpread, list[float]]:
    """The replicas' successes, and each replica's average steps (Table 2's, failures at the limit)."""
    learner = learner_from_checkpoint(run / CHECKPOINT_NAME, make_config("paper"))
    rows, average_steps = [], []
    for replica in range(replicas):
        env = WheelNoiseEnv(0.0 if replica == 0 else wheel_noise)
        try:
            replays = [replay_episode(env, learner, eval_seed, index, seed=replica * SEED_STRIDE + index)
                       for index in range(episodes)]
        finally:
            env.close()
        row = [r.success for r in replays]
        rows.append(row)
        average_steps.append(sum(r.steps for r in replays) / episodes)
        print(f"replica {replica}{' (exact)' if replica == 0 else ''}: {sum(row)}/{episodes} = "
              f"{sum(row) / episodes:.1%}, average steps {average_steps[-1]:.2f}", flush=True)
    return OutcomeSpread.of(rows), average_steps


def ros_log(episodes: int) -> str:
    """The log the run's greedy evaluation on as many arenas wrote (trainer's naming)."""
    return f"{RunConfig(mode=EVAL, eval_episodes=episodes).run_stem}.csv"


def ros_outcomes(run: Path, episodes: int, eval_seed: int) -> tuple[list[bool], float] | None:
    """The run's greedy evaluation through ROS on the same arenas, if it has one: successes, average steps."""
    path = run / ros_log(episodes)
    if not path.exists():
        return None
    with path.open() as handle:
        rows = sorted(csv.DictReader(handle), key=lambda r: int(r["arena_index"]))
    # The arenas that log drove, from the log itself (it may come from another -p eval_seed).
    if [(int(r["arena_seed"]), int(r["arena_index"])) for r in rows] != [(eval_seed, i) for i in range(episodes)]:
        return None
    return [r["success"] == "True" for r in rows], sum(int(r["steps"]) for r in rows) / episodes


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="run folder with checkpoint.pt")
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--replicas", type=int, default=8, help="replica 0 exact, the others perturbed")
    parser.add_argument("--wheel-noise", type=float, default=1e-9)
    parser.add_argument("--eval-seed", type=int, default=EVAL_SEED_OFFSET)
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.replicas < 2:
        parser.error("need --episodes >= 1 and --replicas >= 2")
    print(f"{args.run}: {args.episodes} arenas of seed {args.eval_seed}, {args.replicas} greedy replicas "
          f"(0 exact, the others with wheel noise {args.wheel_noise:g})", flush=True)
    spread, average_steps = replicate(args.run, args.episodes, args.replicas, args.wheel_noise, args.eval_seed)
    print(f"per arena, replicas that reached the victim (of {args.replicas}): "
          + " ".join(map(str, spread.arena_counts)))
    print(f"mean over replicas {spread.mean_rate:.1%}; arenas the replicas disagree on: "
          f"{spread.undecided_arenas} of {args.episodes}")
    print(f"standard error of one {args.episodes}-arena greedy rate from the perturbations alone: "
          f"{100 * spread.perturbation_se:.1f} points (binomial at {spread.mean_rate:.1%}: "
          f"{100 * spread.binomial_se:.1f})")
    print(f"average steps: mean over replicas {sum(average_steps) / len(average_steps):.2f}, per replica "
          f"{min(average_steps):.2f}-{max(average_steps):.2f}")
    found = ros_outcomes(args.run, args.episodes, args.eval_seed)
    if found is not None:
        ros, ros_steps = found
        exact = spread.successes[0]
        differ = [i for i in range(args.episodes) if ros[i] != exact[i]]
        undecided = len(set(differ) & set(spread.undecided_indices))
        print(f"through ROS ({ros_log(args.episodes)}): {sum(ros)}/{args.episodes} = {sum(ros) / args.episodes:.1%}; "
              f"average steps {ros_steps:.2f}; it differs from the exact replica in {len(differ)} arenas, "
              f"{undecided} of them disagreed on by the replicas too")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
