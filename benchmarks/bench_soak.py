"""Soak: memory and file descriptors of both nodes over a whole training run.

Starts ``sar_launch.py train`` (preset strong, 400 episodes: the protocol's training) and samples
the resident set size and the open file descriptors of sim_node and agent_node every 10 s, from
/proc. Prints every sample, then the growth after warm-up (the replay buffer is preallocated, so
RSS should be flat once it is touched; the target: within 50 MB, and no descriptor growth).

    .venv/bin/python benchmarks/bench_soak.py [--preset strong] [--episodes 400] [--max-steps 1000] [--interval 10]
    .venv/bin/python benchmarks/bench_soak.py --attach PID     # a sar_launch.py already running

--attach samples the nodes of a running launcher (e.g. a paper_protocol.sh training) until it ends.
Samples go to --csv as well (default: <output_dir>/soak.csv, or soak_<PID>.csv with --attach).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))

ROOT = Path(__file__).resolve().parents[1]
NODES = ("sim_node", "agent_node")
PAGE = os.sysconf("SC_PAGE_SIZE")
# Growth is read from the first sample at this many episodes on: until then the preallocated replay
# buffer is still being touched page by page (50 000 transitions: about episode 250 of strong).
WARM_UP_EPISODES = 250


@dataclass(frozen=True)
class Sample:
    elapsed_s: float
    episodes: int
    node: str
    pid: int
    rss_mb: float
    fds: int


def node_pids(launcher: int) -> dict[str, int]:
    """The launcher's children by node name (a respawned node has a new pid)."""
    found: dict[str, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, ValueError, IndexError):
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) != launcher:
                continue
            argv = (stat.parent / "cmdline").read_bytes().split(b"\0")
            for name in NODES:
                if any(part.endswith(name.encode()) for part in argv):
                    found[name] = int(stat.parent.name)
    return found


def rss_mb(pid: int) -> float:
    return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE / 2**20


def open_fds(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


def episodes_done(output_dir: Path | None) -> int:
    with contextlib.suppress(OSError, TypeError):
        return max(0, len((output_dir / "episodes.csv").read_text().splitlines()) - 1)
    return -1


def running(pid: int) -> bool:
    """Whether ``pid`` lives (a zombie, ended but not yet reaped, does not)."""
    with contextlib.suppress(OSError):
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    return False


def sample(launcher: int, output_dir: Path | None, interval: float, csv_path: Path) -> list[Sample]:
    samples: list[Sample] = []
    start = time.monotonic()
    with csv_path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(Sample.__dataclass_fields__)
        while running(launcher):
            elapsed, done = time.monotonic() - start, episodes_done(output_dir)
            for name, pid in sorted(node_pids(launcher).items()):
                with contextlib.suppress(OSError):  # the node ended between listing and reading
                    row = Sample(round(elapsed, 1), done, name, pid, round(rss_mb(pid), 1), open_fds(pid))
                    samples.append(row)
                    writer.writerow(row.__dict__.values())
                    handle.flush()
                    print(f"{row.elapsed_s:8.0f} s  ep {row.episodes:4d}  {name:10s} pid {pid:7d}  "
                          f"RSS {row.rss_mb:8.1f} MB  fds {row.fds:4d}", flush=True)
            time.sleep(interval)
    return samples


def report(samples: list[Sample], warm_up_episodes: int) -> None:
    print(f"\nnode        pid      warm-up RSS   last RSS   growth   min fds  max fds  (from episode "
          f"{warm_up_episodes})")
    for name in NODES:
        for pid in sorted({s.pid for s in samples if s.node == name}):
            rows = [s for s in samples if s.pid == pid]
            if len(rows) < 3:
                continue
            warm = [s for s in rows if s.episodes >= warm_up_episodes] or rows[len(rows) // 2:]
            fds = [s.fds for s in warm]
            print(f"{name:10s} {pid:7d}  {warm[0].rss_mb:9.1f} MB {warm[-1].rss_mb:8.1f} MB "
                  f"{warm[-1].rss_mb - warm[0].rss_mb:+7.1f} MB  {min(fds):7d}  {max(fds):7d}  "
                  f"({len(warm)} samples, episodes {warm[0].episodes}-{warm[-1].episodes})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="strong")
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--max-steps", type=int, default=1000, help="the training step limit (the protocol's 1000)")
    parser.add_argument("--interval", type=float, default=10.0, help="s between samples")
    parser.add_argument("--output-dir", type=Path, default=None, help="default: a temporary folder")
    parser.add_argument("--attach", type=int, default=None, metavar="PID", help="a running sar_launch.py")
    parser.add_argument("--csv", type=Path, default=None)
    parser.add_argument("--warm-up-episodes", type=int, default=WARM_UP_EPISODES,
                        help="growth is measured from this episode on (the replay buffer full)")
    args = parser.parse_args()
    if args.attach is not None:
        argv = Path(f"/proc/{args.attach}/cmdline").read_bytes().split(b"\0")
        out = Path(argv[argv.index(b"--output-dir") + 1].decode()) if b"--output-dir" in argv else None
        if out is not None and not out.is_absolute():
            out = Path(os.readlink(f"/proc/{args.attach}/cwd")) / out
        samples = sample(args.attach, out, args.interval, args.csv or Path(f"soak_{args.attach}.csv"))
    else:
        out = (args.output_dir or Path(tempfile.mkdtemp(prefix="sar_soak_"))).resolve()
        out.mkdir(parents=True, exist_ok=True)
        # Recording stays on (record:=light), as in the protocol.
        launcher = subprocess.Popen([sys.executable, str(ROOT / "launch_scripts" / "sar_launch.py"), "train",
                                     "--output-dir", str(out), "-p", f"preset:={args.preset}",
                                     "-p", f"episodes:={args.episodes}", "-p", f"max_steps:={args.max_steps}"],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, cwd=out)
        try:
            samples = sample(launcher.pid, out, args.interval, args.csv or out / "soak.csv")
        finally:
            if launcher.poll() is None:
                launcher.terminate()
        launcher.wait()
    attached = args.attach is not None
    report(samples, args.warm_up_episodes if attached else min(args.warm_up_episodes, args.episodes // 2))


if __name__ == "__main__":
    main()
