"""The privileged teachers driving alone, in-process (DirectEnv, no ROS), per condition: the planner
(sar_agent.planner, told where the victim is) and the search teacher (sar_agent.search_teacher, which
has to see it first).

    PYTHONPATH=sar_msgs_py:sar_sim:sar_agent .venv/bin/python -m launch_scripts.experiments.teacher_sweep
    ... teacher_sweep --teachers search --conditions anywhere paper --arenas 40

Prints success rate and average steps (a failure counts max_steps) per teacher and condition, on
the validation arenas by default.
"""

from __future__ import annotations

import argparse
import time

from launch_scripts.experiments.baseline_sweep import VALIDATION_SEED, condition_options
from launch_scripts.experiments.baseline_sweep import run_episode as drive
from sar_agent.envs import DirectEnv
from sar_agent.planner import PlannerTeacher
from sar_agent.search_teacher import SearchTeacher
from sar_sim.arena import generate_arena
from sar_sim.config import ArenaConfig

TEACHERS = ("planner", "search")


def run_episode(env: DirectEnv, teacher: PlannerTeacher | SearchTeacher, seed: int, index: int, layout: str,
                shift: str, max_steps: int) -> tuple[bool, int]:
    """(success, steps) of one episode the teacher drives; a failure counts max_steps."""
    teacher.reset(generate_arena(ArenaConfig(), seed, index, layout))
    if isinstance(teacher, SearchTeacher):
        return drive(env, lambda obs, info: teacher.act(info["pose"], obs), seed, index, layout, shift, max_steps)
    return drive(env, lambda _, info: teacher.act(info["pose"]), seed, index, layout, shift, max_steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--teachers", nargs="+", choices=TEACHERS, default=list(TEACHERS))
    parser.add_argument("--conditions", nargs="+", default=["paper", "swapped", "anywhere"])
    parser.add_argument("--arenas", type=int, default=40)
    parser.add_argument("--arena-seed", type=int, default=VALIDATION_SEED)
    parser.add_argument("--max-steps", type=int, default=400)
    args = parser.parse_args()
    env = DirectEnv()
    print(f"arena seed {args.arena_seed}, {args.arenas} arenas, {args.max_steps} steps max")
    print(f"{'teacher':<8} {'condition':<14} {'success':>8} {'avg steps':>10} {'time':>7}")
    try:
        for name in args.teachers:
            teacher = SearchTeacher() if name == "search" else PlannerTeacher()
            for condition in args.conditions:
                layout, shift = condition_options(condition)
                start = time.monotonic()
                results = [run_episode(env, teacher, args.arena_seed, k, layout, shift, args.max_steps)
                           for k in range(args.arenas)]
                rate = sum(ok for ok, _ in results) / args.arenas
                steps = sum(s for _, s in results) / args.arenas
                print(f"{name:<8} {condition:<14} {100 * rate:>7.1f}% {steps:>10.1f} "
                      f"{time.monotonic() - start:>6.0f}s", flush=True)
    finally:
        env.close()


if __name__ == "__main__":
    main()
