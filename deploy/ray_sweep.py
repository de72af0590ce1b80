#!/usr/bin/env python3
"""Run the shards of an agv sweep as Ray tasks, on a running Ray cluster or a local one.

Each task runs `agv sweep SPEC --out OUT --shard I/N` as a subprocess: Ray schedules the shards,
agv runs them. A shard's runs depend on their world, seed and overrides only, so the merged
results (`agv sweep-report OUT`) are the same as one unsharded `agv sweep` gives, whatever node
ran which shard. On a real cluster OUT must be a folder every node sees (NFS, a shared volume)
and `--agv` a binary every node has (the container image of deploy/Dockerfile).

    python deploy/ray_sweep.py SPEC.toml --out OUT --shards 8            # a local Ray
    python deploy/ray_sweep.py SPEC.toml --out OUT --shards 64 --address auto
    agv sweep-report OUT --html OUT/report.html

Exit status: 0 when every shard finished and every run passed, 1 when every shard finished and
some run failed, 2 when a shard could not finish (its output is printed).
"""

import argparse
import os
import subprocess
import sys


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", help="the sweep spec (TOML)")
    ap.add_argument("--out", required=True, help="the results folder, shared by every shard")
    ap.add_argument("--shards", type=int, required=True, help="how many shards (Ray tasks)")
    ap.add_argument("--agv", default="agv", help="the agv binary (default: agv on PATH)")
    ap.add_argument("--robot", help="the robot file, as agv's --robot")
    ap.add_argument("--jobs-per-shard", type=int, default=1, help="runs at a time in one shard; the task asks Ray for that many CPUs")
    ap.add_argument("--record", default="failed", choices=["failed", "all", "none"])
    ap.add_argument("--address", default=None, help="a running cluster ('auto', or host:port); default: start a local Ray")
    ap.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: the machine's)")
    args = ap.parse_args()
    if args.shards < 1 or args.jobs_per_shard < 1:
        print("error: --shards and --jobs-per-shard must be at least 1", file=sys.stderr)
        return 2

    try:
        import ray
    except ImportError:
        print("error: the ray package is not installed (scripts/setup.sh installs it into $AGV_VENV)", file=sys.stderr)
        return 2

    # Absolute paths: a task's working directory is not the driver's on another node.
    spec = os.path.abspath(args.spec)
    out = os.path.abspath(args.out)
    agv = args.agv if os.sep not in args.agv else os.path.abspath(args.agv)
    robot = os.path.abspath(args.robot) if args.robot else None
    os.makedirs(out, exist_ok=True)

    init = dict(include_dashboard=False, log_to_driver=False)
    if args.address:
        init["address"] = args.address
    else:
        init.update(num_cpus=args.num_cpus, object_store_memory=100 * 1024 * 1024)
    ray.init(**init)

    @ray.remote
    def shard(index: int):
        cmd = [agv] + (["--robot", robot] if robot else []) + [
            "sweep", spec, "--out", out,
            "--shard", f"{index}/{args.shards}",
            "--jobs", str(args.jobs_per_shard),
            "--record", args.record,
        ]
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=out)
        return index, r.returncode, r.stdout, r.stderr

    tasks = [shard.options(num_cpus=args.jobs_per_shard).remote(i) for i in range(args.shards)]
    worst = 0
    for index, rc, stdout, stderr in ray.get(tasks):
        last = stdout.strip().splitlines()[-1:] or [""]
        print(f"shard {index}/{args.shards}: exit {rc}: {last[0]}")
        if rc not in (0, 1):
            worst = 2
            sys.stdout.write(stdout[-4000:])
            sys.stderr.write(stderr[-4000:])
        elif rc == 1:
            worst = max(worst, 1)
    ray.shutdown()
    return worst


if __name__ == "__main__":
    sys.exit(main())
