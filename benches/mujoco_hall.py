#!/usr/bin/env python3
"""The simulator alone beside MuJoCo, in one run (issue 19).

MuJoCo's counterpart of `agv run worlds/bench_hall.toml --perception off`: a 40 x 20 m hall with
four walls and 60 boxes of 0.5 to 3 m from a seeded layout kept 1.5 m clear of the route, a
robot (a 0.9 x 0.6 x 0.3 m chassis of 100 kg with two wheels, on planar joints: x, y and yaw,
each with a velocity servo; a wheeled model on hinges balanced badly on its contacts and was
dropped) driving 30 m along the hall at 1 m/s, physics at 200 Hz,
and a stereo pair of 640 x 480 cameras (fy = 500 px, as robot/agv.toml; 0.3 m baseline at
0.85 m, pitched 0.2 rad down) rendered and read back at 10 Hz. MuJoCo draws it untextured and
lit by its headlight and one directional light, without antialiasing; agv draws textured,
mip-mapped materials lit by ceiling lamps and adds its camera model (noise), so the comparison
favours MuJoCo's images.

The two are run interleaved, `--rounds` times each, so that the machine's drift falls on both;
each line is one run; the summary is the median of each.

    MUJOCO_GL=egl python benches/mujoco_hall.py --agv $CARGO_TARGET_DIR/release/agv --rounds 5

(`scripts/setup.sh --bench` installs mujoco into the venv; EGL on Mesa's llvmpipe renders it
without a display, on the same two cores lavapipe uses for agv.)
"""

import argparse
import os
import re
import statistics
import subprocess
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STEP_HZ = 200
CAMERA_EVERY = 20  # 10 Hz
SIM_S = 35.4  # agv's bench_hall run simulates 35.4 s (it reaches the goal at 32.4 s)


def hall_xml(seed: int) -> str:
    rng = np.random.default_rng(seed)
    boxes = []
    while len(boxes) < 60:
        sx, sy, sz = rng.uniform(0.5, 3.0, size=3)
        x, y = rng.uniform(1.0, 39.0), rng.uniform(1.0, 19.0)
        # Kept 1.5 m clear of the route (y = 10, x from 4 to 36).
        if abs(y - 10.0) < sy / 2 + 0.3 + 1.5 and 2.5 < x < 37.5:
            continue
        yaw = rng.uniform(0, np.pi)
        boxes.append(
            f'<geom type="box" size="{sx / 2:.3f} {sy / 2:.3f} {sz / 2:.3f}" '
            f'pos="{x:.3f} {y:.3f} {sz / 2:.3f}" euler="0 0 {yaw:.3f}" rgba="0.6 0.5 0.4 1"/>'
        )
    walls = [
        ("20 -0.1 1.5", "20 0.1 1.5"),
        ("20 20.1 1.5", "20 0.1 1.5"),
        ("-0.1 10 1.5", "0.1 10 1.5"),
        ("40.1 10 1.5", "0.1 10 1.5"),
    ]
    wall_xml = "\n".join(
        f'<geom type="box" pos="{p}" size="{s}" rgba="0.8 0.8 0.8 1"/>' for p, s in walls
    )
    fovy = np.degrees(2 * np.arctan(240 / 500))
    # MuJoCo cameras look along -z with y up; xyaxes gives the camera's x and y in the body
    # frame (x ahead, y left, z up): x to the right (-y), y up and tilted back by the pitch.
    p = 0.2
    cam = (
        f'xyaxes="0 -1 0 {np.sin(p):.4f} 0 {np.cos(p):.4f}" fovy="{fovy:.3f}"'
    )
    return f"""
<mujoco model="bench_hall">
  <option timestep="{1 / STEP_HZ}" integrator="implicitfast"/>
  <visual><global offwidth="640" offheight="480"/><quality shadowsize="0" offsamples="0"/></visual>
  <worldbody>
    <light directional="true" dir="0.3 0.2 -1" diffuse="0.6 0.6 0.6"/>
    <geom type="plane" size="20 10 0.1" pos="20 10 0" rgba="0.5 0.5 0.5 1"/>
    {wall_xml}
    {"".join(boxes)}
    <body name="robot" pos="4 10 0.2">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <geom type="box" size="0.45 0.3 0.15" mass="100" rgba="0.9 0.6 0.1 1"/>
      <geom type="cylinder" size="0.1 0.03" pos="0.2 0.33 -0.1" euler="1.5708 0 0" mass="2"/>
      <geom type="cylinder" size="0.1 0.03" pos="0.2 -0.33 -0.1" euler="1.5708 0 0" mass="2"/>
      <camera name="left" pos="0.45 0.15 0.7" {cam}/>
      <camera name="right" pos="0.45 -0.15 0.7" {cam}/>
    </body>
  </worldbody>
  <actuator>
    <velocity joint="x" kv="2000"/>
    <velocity joint="y" kv="2000"/>
    <velocity joint="yaw" kv="500"/>
  </actuator>
</mujoco>
"""


def run_mujoco(seed: int) -> dict:
    model = mujoco.MjModel.from_xml_string(hall_xml(seed))
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, 480, 640)
    data.ctrl[:] = [1.0, 0.0, 0.0]  # 1 m/s ahead
    steps = int(round(SIM_S * STEP_HZ))
    gray_sum = 0.0
    capture_s = 0.0
    t0 = time.perf_counter()
    for k in range(steps):
        if k == 30 * STEP_HZ:
            data.ctrl[:] = [0.0, 0.0, 0.0]  # 30 m driven: stop, as agv's robot stops at its goal
        mujoco.mj_step(model, data)
        if k % CAMERA_EVERY == 0:
            c0 = time.perf_counter()
            for cam in ("left", "right"):
                renderer.update_scene(data, camera=cam)
                px = renderer.render()
                gray_sum += float(px[240, 320, 0])
            capture_s += time.perf_counter() - c0
    wall = time.perf_counter() - t0
    captures = (steps + CAMERA_EVERY - 1) // CAMERA_EVERY
    return {
        "factor": SIM_S / wall,
        "wall": wall,
        "capture_ms": 1e3 * capture_s / captures,
        "x": float(data.qpos[0]),
        "seen": gray_sum > 0,
    }


def run_agv(agv: str) -> dict:
    out = subprocess.run(
        [agv, "run", os.path.join(ROOT, "worlds/bench_hall.toml"), "--perception", "off"],
        capture_output=True,
        text=True,
        check=False,
    )
    text = out.stdout + out.stderr
    m = re.search(r"([0-9.]+) s simulated in ([0-9.]+) s wall: real-time factor ([0-9.]+)", text)
    if out.returncode != 0 or not m:
        sys.exit(f"agv run failed (exit {out.returncode}):\n{text}")
    sim, wall = float(m.group(1)), float(m.group(2))
    return {"factor": sim / wall, "wall": wall}


def main() -> None:
    target = os.environ.get("CARGO_TARGET_DIR", "/var/tmp/agv-target")
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--agv", default=os.path.join(target, "release/agv"))
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seed", type=int, default=19)
    args = ap.parse_args()
    if args.rounds < 1:
        sys.exit("--rounds must be at least 1")
    if not os.path.exists(args.agv):
        sys.exit(f"{args.agv}: no agv binary (cargo build --release --bin agv, or give --agv)")
    print(f"mujoco {mujoco.__version__} (MUJOCO_GL={os.environ['MUJOCO_GL']}), agv {args.agv}")
    mj, ag = [], []
    for r in range(args.rounds):
        a = run_mujoco(args.seed)
        b = run_agv(args.agv)
        mj.append(a)
        ag.append(b)
        print(
            f"round {r + 1}: mujoco {a['factor']:.1f}x ({a['wall']:.2f} s wall, "
            f"{a['capture_ms']:.1f} ms a stereo capture, robot at x = {a['x']:.1f} m), "
            f"agv {b['factor']:.1f}x ({b['wall']:.2f} s wall)"
        )
    fm = statistics.median(x["factor"] for x in mj)
    fa = statistics.median(x["factor"] for x in ag)
    cm = statistics.median(x["capture_ms"] for x in mj)
    print(f"median of {args.rounds}: mujoco {fm:.1f}x ({cm:.1f} ms a stereo capture), agv {fa:.1f}x: agv/mujoco {fa / fm:.2f}")


if __name__ == "__main__":
    main()
