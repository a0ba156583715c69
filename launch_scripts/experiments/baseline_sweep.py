"""Evaluate the hand-written baseline (sar_agent.baseline.VictimSeeker) in-process, per condition.

    PYTHONPATH=sar_msgs_py:sar_sim:sar_agent .venv/bin/python -m launch_scripts.experiments.baseline_sweep
    ... baseline_sweep --conditions paper swapped latency --arenas 40

A condition is a layout (paper, swapped, anywhere: nominal look) or a shift on the paper layout.
Prints success rate and average steps (a failure counts max_steps) per condition. Tune on the
validation arenas (seed 1_000_000, the default); the held-out test seed is for the final report only.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from sar_agent.baseline import BaselineConfig, VictimSeeker
from sar_agent.envs import DirectEnv
from sar_sim.arena import LAYOUTS
from sar_sim.randomization import SHIFTS

VALIDATION_SEED = 1_000_000
DEFAULT_CONDITIONS = ("paper", "swapped", "anywhere", *SHIFTS)  # hires last: it renders slowly


def condition_options(name: str) -> tuple[str, str]:
    """(layout, shift) of a condition name."""
    if name in LAYOUTS:
        return name, ""
    if name in SHIFTS:
        return "paper", name
    raise SystemExit(f"unknown condition {name!r}: one of {sorted(LAYOUTS)} or {sorted(SHIFTS)}")


# A controller: the action for the latest frame and the env's info (the map teachers read its pose).
Controller = Callable[[np.ndarray, dict[str, Any]], int]


def run_episode(env: DirectEnv, act: Controller, seed: int, index: int, layout: str, shift: str,
                max_steps: int) -> tuple[bool, int]:
    """(success, steps) of one episode driven by ``act`` (reset by the caller); a failure counts max_steps."""
    obs, info = env.reset(options={"arena_seed": seed, "arena_index": index, "max_steps": max_steps,
                                   "layout": layout, "shift": shift})
    for step in range(1, max_steps + 1):
        obs, _, terminated, truncated, info = env.step(act(obs, info))
        if terminated:
            return True, step
        if truncated:
            break
    return False, max_steps


def evaluate(env: DirectEnv, config: BaselineConfig, name: str, seed: int, arenas: int,
             max_steps: int) -> tuple[float, float, list[int]]:
    """(success rate, average steps, failed arena indices) of one condition."""
    layout, shift = condition_options(name)
    seeker = VictimSeeker(config)
    results = []
    for k in range(arenas):
        seeker.reset()
        results.append(run_episode(env, lambda obs, _: seeker.act(obs), seed, k, layout, shift, max_steps))
    failed = [k for k, (ok, _) in enumerate(results) if not ok]
    return 1.0 - len(failed) / arenas, sum(steps for _, steps in results) / arenas, failed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--conditions", nargs="+", default=list(DEFAULT_CONDITIONS))
    parser.add_argument("--arenas", type=int, default=40)
    parser.add_argument("--arena-seed", type=int, default=VALIDATION_SEED)
    parser.add_argument("--max-steps", type=int, default=400)
    parser.add_argument("--show-failures", action="store_true", help="list the failed arena indices")
    args = parser.parse_args()
    env = DirectEnv()
    config = BaselineConfig()
    print(f"baseline on arena seed {args.arena_seed}, {args.arenas} arenas, {args.max_steps} steps max")
    print(f"{'condition':<14} {'success':>8} {'avg steps':>10} {'time':>7}")
    try:
        for name in args.conditions:
            start = time.monotonic()
            rate, steps, failed = evaluate(env, config, name, args.arena_seed, args.arenas, args.max_steps)
            extra = f"  failed: {failed}" if args.show_failures else ""
            print(f"{name:<14} {100 * rate:>7.1f}% {steps:>10.1f} {time.monotonic() - start:>6.0f}s{extra}", flush=True)
    finally:
        env.close()


if __name__ == "__main__":
    main()
