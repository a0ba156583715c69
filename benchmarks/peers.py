"""Peers: an off-the-shelf learner on the same task and budget as one of our runs, evaluated the same way.

``sb3_dqn``: Stable-Baselines3 ``DQN("CnnPolicy")`` (its NatureCNN) on two stacked frames (a
plain channel-stacking ``VecFrameStack``), with the hyperparameters a user would start from:
gamma 0.9, buffer 50 000, batch 32, train_freq 4, target update 1000, learning_starts 1000, lr
2.5e-4, epsilon 1 -> 0.1 over the first 25 % of the steps. It trains in-process on ``DirectEnv``
(the run's arena sequence: seed, then arena 0, 1, ...; the 1000-step limit) for exactly the env
steps the run took (from its ``episodes.csv``), then plays the run's held-out arenas greedily
(those its own evaluation played: the ``arena_seed`` of its ``eval_*_summary.json``, else 1 000 000 as
``paper_protocol.sh`` evaluates every seed; 400-step limit), 40 and 100 of them. Its summaries go next to the
run's, as ``peer_sb3_dqn_eval_40_summary.json``, so ``launch_scripts/results_table.py`` puts the two
side by side; its model as ``peer_sb3_dqn.zip``.

    .venv/bin/python benchmarks/peers.py runs/strong                 # budget from runs/strong/episodes.csv
    .venv/bin/python benchmarks/peers.py runs/strong --steps 20000 --eval 40
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

import torch

from sar_agent.atomic import write_text_atomically
from sar_agent.envs import DirectEnv
from sar_agent.tables import rate, summarize
from sar_agent.task import TaskConfig
from sar_agent.trainer import EVAL_SEED_OFFSET, EVAL_STEP_LIMIT, EpisodeRecord, write_episode_log

PEER = "sb3_dqn"
SB3_DQN = dict(gamma=0.9, buffer_size=50_000, batch_size=32, train_freq=4, target_update_interval=1000,
               learning_starts=1000, learning_rate=2.5e-4, exploration_fraction=0.25,
               exploration_initial_eps=1.0, exploration_final_eps=0.1)
FRAMES = 2  # as strong


def run_budget(run: Path) -> tuple[int, int]:
    """(env steps the run trained for, its training seed)."""
    with (run / "episodes.csv").open() as handle:
        steps = sum(int(row["steps"]) for row in csv.DictReader(handle))
    summary = run / "episodes_summary.json"
    seed = int(json.loads(summary.read_text()).get("arena_seed", 0)) if summary.exists() else 0
    return steps, seed


def held_out_seed(run: Path) -> int:
    """The arena seed the run itself was evaluated on (the protocol's 1 000 000 for every training seed)."""
    for summary in sorted(run.glob("eval_*_summary.json")):
        return int(json.loads(summary.read_text())["arena_seed"])
    return EVAL_SEED_OFFSET


def stacked(env_factory: Any, seed: int) -> Any:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecFrameStack

    return VecFrameStack(make_vec_env(env_factory, n_envs=1, seed=seed), n_stack=FRAMES)


def train(steps: int, seed: int, settings: dict[str, Any]) -> tuple[Any, float]:
    from stable_baselines3 import DQN

    torch.set_num_threads(1)  # one thread: the same run every time on a CPU
    env = stacked(DirectEnv, seed)  # reset(seed) starts the arena sequence of `seed`; 1000-step limit
    model = DQN("CnnPolicy", env, seed=seed, verbose=0, **settings)
    started = time.perf_counter()
    model.learn(total_timesteps=steps)
    env.close()
    return model, time.perf_counter() - started


def evaluate(model: Any, episodes: int, arena_seed: int) -> list[EpisodeRecord]:
    """Greedy episodes on arenas (arena_seed, 0 .. episodes - 1), the evaluation step limit."""
    env = stacked(lambda: DirectEnv(task_config=TaskConfig(max_steps=EVAL_STEP_LIMIT)), arena_seed)
    records: list[EpisodeRecord] = []
    obs, steps, episode_return, started = env.reset(), 0, 0.0, time.perf_counter()
    while len(records) < episodes:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, done, info = env.step(action)
        steps += 1
        episode_return += float(reward[0])
        if done[0]:
            wall = time.perf_counter() - started
            records.append(EpisodeRecord("eval", 0, len(records), steps, bool(info[0]["success"]), episode_return,
                                         0.0, float("nan"), arena_seed, len(records), steps / wall, wall,
                                         float(info[0]["distance"])))
            steps, episode_return, started = 0, 0.0, time.perf_counter()
    env.close()
    return records


def write(run: Path, stem: str, records: list[EpisodeRecord], extra: dict[str, Any]) -> dict[str, Any]:
    write_episode_log(run / f"{stem}.csv", records)
    summary = {"mode": "eval", "preset": f"peer_{PEER}", "arena_seed": records[0].arena_seed,
               "step_limit": EVAL_STEP_LIMIT, "shift": "", "wall_time_s": sum(r.wall_time for r in records),
               "table2": summarize(records), **extra}
    write_text_atomically(run / f"{stem}_summary.json", json.dumps(summary, indent=2, default=float))
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a training run's folder (its episodes.csv gives the budget)")
    parser.add_argument("--steps", type=int, default=0, help="env steps (default: the run's)")
    parser.add_argument("--eval", type=int, nargs="+", default=[40, 100], help="held-out arenas per evaluation")
    parser.add_argument("--learning-starts", type=int, default=SB3_DQN["learning_starts"],
                        help="SB3's learning_starts (smaller only for tiny smoke runs)")
    args = parser.parse_args()
    budget, seed = run_budget(args.run)
    steps = args.steps or budget
    settings = {**SB3_DQN, "learning_starts": args.learning_starts}
    print(f"peer {PEER}: {steps} env steps (the run took {budget}), seed {seed}; {settings}", flush=True)
    model, train_seconds = train(steps, seed, settings)
    model.save(args.run / f"peer_{PEER}.zip")
    print(f"trained in {train_seconds:.0f} s", flush=True)
    eval_seed = held_out_seed(args.run)
    extra = {"env_steps": steps, "train_wall_time_s": train_seconds, "settings": settings, "seed": seed}
    for episodes in args.eval:
        summary = write(args.run, f"peer_{PEER}_eval_{episodes}", evaluate(model, episodes, eval_seed),
                        extra)
        table = summary["table2"]
        print(f"greedy on {episodes} held-out arenas: success {rate(table['success_rate'])}, average steps "
              f"{table['average_steps']:.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
