"""Collection throughput with N robots (simulators) on one learner, through ROS.

For each N it starts ``sar_launch.py --robots N`` in random mode (collection alone) and in train
mode with a preset (collection and learning, the preset's update ratio per env step), and reads
env steps per second from the run's CSV log as it grows: from the end of the first round (after
start-up) to the last episode. Mode ``train_process``: train with the learner's gradient steps in a
process of their own (``learner_process``). Mode ``inprocess``: the same random collection without ROS, N
``ProcessEnv`` worlds (a process each) behind the same Runner. Prints steps/s, the ratio to N = 1
and the scaling efficiency steps/s(N) / (N x steps/s(1)), and the same per core of this machine.
``--rounds R`` repeats every configuration, interleaved, and prints medians and per-round ratios to
the first configuration.

    .venv/bin/python benchmarks/bench_robots.py [--robots 1 2 3] [--episodes 24] [--max-steps 100]
                                                [--preset strong] [--modes random train train_process]
                                                [--rounds 3]
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))

ROOT = Path(__file__).resolve().parents[1]
NO_POLLING = ("-p", "observation_poll_period:=0.0", "-s", "command_poll_period:=0.0")


def steps_in(log: Path) -> tuple[int, int]:
    """(episodes, env steps) in a run's CSV log so far."""
    try:
        with log.open() as handle:
            rows = list(csv.DictReader(handle))
    except (OSError, csv.Error):
        return 0, 0
    return len(rows), sum(int(row["steps"]) for row in rows if row.get("steps"))


CPU_BUSY: list[float] = []  # cores kept busy by the last ROS run (all its processes' CPU s per wall s)
# CPU s of the last ROS run's processes by role (sim_node, agent_node, learner process), last seen alive.
CPU_BY_ROLE: dict[str, float] = {}
ROLES = (("learner", "sar_agent.dqn.learner_worker"), ("agent", "agent_node"), ("simulators", "sim_node"))
_TICKS = os.sysconf("SC_CLK_TCK")


def descendants_cpu(root: int) -> dict[int, tuple[str, float]]:
    """(role, CPU s) of every process below ``root`` that has one of ROLES in its command line."""
    parents, found = {}, {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            command = (stat.parent / "cmdline").read_bytes().decode(errors="replace")
        except (OSError, IndexError):
            continue
        pid = int(stat.parent.name)
        parents[pid] = int(fields[1])
        role = next((name for name, needle in ROLES if needle in command), None)
        if role:
            found[pid] = (role, (int(fields[11]) + int(fields[12])) / _TICKS)
    below = {}
    for pid, entry in found.items():
        ancestor = parents.get(pid)
        while ancestor not in (None, 0, 1, root):
            ancestor = parents.get(ancestor)
        if ancestor == root:
            below[pid] = entry
    return below


def measure(mode: str, robots: int, episodes: int, max_steps: int, preset: str, out: Path,
            polling: bool) -> float:
    """Env steps per second over the run after its first round."""
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.monotonic()
    training = mode in ("train", "train_process")
    count = "episodes" if training else "eval_episodes"
    args = [sys.executable, str(ROOT / "launch_scripts" / "sar_launch.py"), "train" if training else mode,
            "--robots", str(robots),
            "--output-dir", str(out), "--max-restarts", "0", "-p", f"{count}:={episodes}",
            "-p", f"max_steps:={max_steps}", "-p", "record:=off", "-p", f"episodes_per_part:={episodes}",
            # Rounds of one episode per robot: the log grows every round, and with episodes of one
            # length (the step limit) no robot waits for another's longer one.
            "-p", f"round_episodes:={robots}",
            *(("-p", f"preset:={preset}", "-p", "learning_starts:=200") if training else ()),
            *(("-p", "learner_process:=true") if mode == "train_process" else ()),
            *(() if polling else NO_POLLING)]
    log = out / ("episodes.csv" if training else f"random_{episodes}.csv")
    with (out.parent / f"{out.name}.log").open("w") as output:
        process = subprocess.Popen(args, stdout=output, stderr=subprocess.STDOUT)
        first: tuple[float, int] | None = None
        last: tuple[float, int] = (0.0, 0)
        seen: dict[int, tuple[str, float]] = {}
        polls = 0
        while process.poll() is None:
            polls += 1
            if polls % 10 == 0:  # every 0.5 s: each process's CPU time, kept from its last sighting
                seen.update(descendants_cpu(process.pid))
            done, steps = steps_in(log)
            now = time.monotonic()
            if done and first is None:
                first = (now, steps)
            if steps != last[1]:
                last = (now, steps)
            time.sleep(0.05)
        if process.returncode != 0:
            raise SystemExit(f"{mode} with {robots} robots failed (code {process.returncode}); see {out}.log")
    CPU_BY_ROLE.clear()
    for role, cpu_s in seen.values():
        CPU_BY_ROLE[role] = CPU_BY_ROLE.get(role, 0.0) + cpu_s
    now = resource.getrusage(resource.RUSAGE_CHILDREN)  # the launcher waited for its nodes: they count
    cpu = (now.ru_utime + now.ru_stime) - (used.ru_utime + used.ru_stime)
    CPU_BUSY[:] = [cpu / (time.monotonic() - started)]
    done, steps = steps_in(log)
    if first is None or steps == first[1]:
        raise SystemExit(f"{mode} with {robots} robots: too few episodes to measure (raise --episodes)")
    return (steps - first[1]) / (last[0] - first[0])


def measure_in_process(robots: int, episodes: int, max_steps: int, out: Path) -> float:
    """Random collection on N ProcessEnvs: env steps per second after the first round."""
    from sar_agent.presets import make_config
    from sar_agent.process_env import ProcessEnv
    from sar_agent.trainer import RunConfig, RunHooks, Runner

    marks: list[tuple[float, int]] = []

    class Clock(RunHooks):
        def on_episode_saved(self, record: object) -> None:
            marks.append((time.monotonic(), runner.next_episode))

    envs = [ProcessEnv() for _ in range(robots)]
    try:
        run = RunConfig(mode="random", eval_episodes=episodes, max_steps=max_steps, output_dir=out,
                        episodes_per_part=episodes, round_episodes=robots)
        runner = Runner(envs, run, make_config("paper"), hooks=Clock(), log=lambda _line: None)
        runner.execute()
    finally:
        for env in envs:
            env.close()
    steps = {r.episode: r.steps for r in runner.records}
    first = next(i for i, (_, done) in enumerate(marks) if done >= robots)
    counted = sum(steps[e] for e in range(marks[first][1], episodes))
    return counted / (marks[-1][0] - marks[first][0])


def run_one(mode: str, robots: int, args: argparse.Namespace, out: Path) -> tuple[float, str]:
    """(env steps/s, the CPU figures to print) of one run."""
    if mode == "inprocess":
        return measure_in_process(robots, args.episodes, args.max_steps, out), ""
    rate = measure(mode, robots, args.episodes, args.max_steps, args.preset, out, args.polling)
    busy = f", {CPU_BUSY[0]:.2f} cores busy" if CPU_BUSY else ""
    if CPU_BY_ROLE:  # CPU ms per env step of the whole run, by process
        total_steps = steps_in(out / ("episodes.csv" if mode.startswith("train") else f"random_{args.episodes}.csv"))[1]
        busy += "; CPU ms per env step: " + ", ".join(
            f"{role} {1000 * cpu / max(total_steps, 1):.2f}" for role, cpu in sorted(CPU_BY_ROLE.items()))
    return rate, busy


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--episodes", type=int, default=24, help="per run, over all robots")
    parser.add_argument("--max-steps", type=int, default=100, help="episode step limit")
    parser.add_argument("--preset", default="strong")
    parser.add_argument("--modes", nargs="+", default=["random", "train", "inprocess"],
                        choices=["random", "train", "train_process", "inprocess"],
                        help="train_process: train with the learner in a process of its own (learner_process)")
    parser.add_argument("--polling", action="store_true", help="keep the nodes' polling waits (default: block)")
    parser.add_argument("--rounds", type=int, default=1,
                        help="repeat every configuration, interleaved; medians and ratios over the rounds")
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    print(f"{cores} cores; {args.episodes} episodes of at most {args.max_steps} steps per run; lockstep; "
          f"preset {args.preset} in train mode; ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}")
    # The machine's speed drifts by up to 2x over minutes (measured): compare configurations only
    # within a round, where they ran back to back, and report the median of those ratios.
    rates: dict[tuple[str, int], list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="bench_robots_") as folder:
        for round_number in range(1, args.rounds + 1):
            for mode in args.modes:
                for robots in args.robots:
                    out = Path(folder) / f"{mode}_{robots}_{round_number}"
                    rate, busy = run_one(mode, robots, args, out)
                    rates.setdefault((mode, robots), []).append(rate)
                    one = rates.get((mode, 1), [None])[-1]
                    ratio = f"{rate / one:5.2f}x N=1, efficiency {rate / (robots * one):4.2f}" if one else ""
                    print(f"round {round_number} {mode} N={robots}: {rate:7.1f} env steps/s "
                          f"({rate / cores:6.1f} per core) {ratio}{busy}", flush=True)
    if args.rounds > 1:
        print_summary(rates, args)
    return 0


def print_summary(rates: dict[tuple[str, int], list[float]], args: argparse.Namespace) -> None:
    """Medians per configuration and, per round, ratios against the first configuration listed."""
    reference = (args.modes[0], args.robots[0])
    print(f"medians over {args.rounds} rounds; ratio: median of the per-round ratios to {reference[0]} "
          f"N={reference[1]}")
    for (mode, robots), values in rates.items():
        ratios = [value / base for value, base in zip(values, rates[reference])]
        label = f"{mode} N={robots}"
        print(f"  {label:20s} {statistics.median(values):7.1f} env steps/s   "
              f"ratio {statistics.median(ratios):5.2f}x  (rounds: {', '.join(f'{r:.2f}' for r in ratios)})")


if __name__ == "__main__":
    sys.exit(main())
