"""The walker's plan ticks as arrays, and the script that saved `plan_ticks.npz` from a commit.

`plan_ticks.npz` holds, for the default robot's tripod, ripple and wave and one turning tripod
walk, every tick of `plan_walk` (inputs, θ3, feet, poses, contacts, static margins, centres of
mass, foot forces, servo torques), as computed by the code of the commit named in it
(`commit`). It was made by

    python tests/data/plan_ticks.py --commit c3ed5b5

which checks that commit out in a temporary git worktree, runs `arrays()` there with that
worktree's `app`, and writes the file. `tests/test_physics_plan_bits.py` compares the
present code's ticks with it to the bit.
"""

from __future__ import annotations

import argparse
import pathlib
import platform
import subprocess
import sys
import tempfile

import numpy as np
from numpy._core import _multiarray_umath as umath

HERE = pathlib.Path(__file__).resolve().parent
OUT = HERE / "plan_ticks.npz"

WALKS = {
    # name: (gait, cycles, velocity (vx mm/s, vy mm/s, yaw deg/s) or None for the nominal)
    "tripod": ("tripod", 3.0, None),
    "ripple": ("ripple", 1.0, None),
    "wave": ("wave", 1.0, None),
    "turning": ("tripod", 2.0, (20.0, 5.0, 15.0)),
}
FIELDS = ("t", "inputs", "theta3", "feet", "pose", "contact", "margin", "com", "forces", "torques")


def arrays() -> dict[str, np.ndarray]:
    """Every walk's ticks as arrays (`<walk>/<field>`), from the `app` on the import path."""
    from app.hexapod.gait import GAITS
    from app.hexapod.robot import Robot
    from app.hexapod.walker import Velocity
    from app.physics.walk import plan_walk

    robot = Robot.default()
    out: dict[str, np.ndarray] = {}
    for name, (gait, cycles, vel) in WALKS.items():
        velocity = None if vel is None else Velocity.from_mm_deg(*vel)
        plan = plan_walk(robot, GAITS[gait], velocity=velocity, cycles=cycles)
        ticks = plan.ticks
        rows = {
            "t": [k.t for k in ticks],
            "inputs": [k.solution.inputs for k in ticks],
            "theta3": [k.solution.theta3 for k in ticks],
            "feet": [k.solution.feet_world for k in ticks],
            "pose": [[k.pose.x, k.pose.y, k.pose.z, k.pose.roll, k.pose.pitch, k.pose.yaw] for k in ticks],
            "contact": [k.contact for k in ticks],
            "margin": [k.stability.margin for k in ticks],
            "com": [k.stability.com for k in ticks],
            "forces": [k.stability.forces for k in ticks],
            "torques": [k.stability.torques for k in ticks],
        }
        for field in FIELDS:
            out[f"{name}/{field}"] = np.array(rows[field])
    return out


def made_with() -> str:
    """What the last bits of a float computation may depend on besides the code: numpy's version
    (its SIMD loops change between releases), the machine, and the SIMD targets numpy dispatches
    to on this CPU (the same numpy sums and takes sines in other orders with AVX-512 than without:
    the ticks then differ by about 1e-16 of their scale)."""
    # numpy's own record of the targets it found on this CPU, the one `np.show_runtime` prints.
    simd = [t for t in umath.__cpu_dispatch__ if umath.__cpu_features__.get(t)]
    return f"numpy {np.__version__} on {platform.machine()} ({' '.join(simd) or 'baseline'})"


def _from_commit(commit: str) -> None:
    root = pathlib.Path(subprocess.check_output(["git", "rev-parse", "--show-toplevel"], text=True).strip())
    full = subprocess.check_output(["git", "rev-parse", commit], cwd=root, text=True).strip()
    with tempfile.TemporaryDirectory() as tmp:
        tree = pathlib.Path(tmp) / "tree"
        subprocess.check_call(["git", "worktree", "add", "--detach", str(tree), full], cwd=root)
        try:
            # This file from here, the `app` from the commit's tree.
            code = (
                "import sys; sys.path.insert(0, sys.argv[1]); sys.path.insert(1, sys.argv[2]);"
                "import numpy as np, app, plan_ticks;"
                "assert app.__file__.startswith(sys.argv[1]), app.__file__;"
                "np.savez_compressed(sys.argv[3], commit=np.array(sys.argv[4]),"
                " made_with=np.array(plan_ticks.made_with()), **plan_ticks.arrays())"
            )
            args = [sys.executable, "-c", code, str(tree), str(HERE), str(OUT), full]
            subprocess.check_call(args, cwd=tree)
        finally:
            subprocess.check_call(["git", "worktree", "remove", "--force", str(tree)], cwd=root)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="write tests/data/plan_ticks.npz from a commit's code")
    parser.add_argument("--commit", required=True)
    _from_commit(parser.parse_args().commit)
