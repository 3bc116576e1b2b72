"""`antleg workspace`: the workspace volume with θ3 held fixed and free, beside the paper's."""

from __future__ import annotations

import argparse
import math

from app import workspace as W
from app.commands._files import STDOUT, Output, Outputs, add_force_argument, plan_outputs
from app.commands._output import dumps, rounded
from app.commands._settings import output_file
from app.commands.errors import UsageError
from app.kinematics import Leg
from app.textfile import shown

USES_LEG = True

_NEITHER = (
    "Neither reading reproduces both of the paper's figures (it gives no link lengths or strokes "
    "and does not say what it held fixed)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """`--step`, `--theta3-step`, `--reading`, `--converge`, `--json`, `--export`."""
    parser.add_argument(
        "--step", metavar="MM", type=float, default=1.0, help="grid spacing in mm (default 1)"
    )
    parser.add_argument(
        "--theta3-step",
        metavar="DEG",
        type=float,
        default=None,
        help="largest theta3 sample spacing in degrees (default 10, finer for small strokes)",
    )
    parser.add_argument(
        "--reading",
        choices=("theta3", "channel3", "both"),
        default="both",
        help="what 'theta3 fixed' means: leg-plane roll theta3 = 0, channel 3 at neutral, or both "
        "(default both; the first listed is the main figure)",
    )
    parser.add_argument(
        "--converge", action="store_true", help="also compute at STEP/2 and report the change"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--export",
        type=output_file,
        metavar="FILE.ply",
        default=None,
        help="write the theta3-free cloud as a PLY point cloud (metres), coloured by the theta3 reaching it",
    )
    add_force_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Compute and print."""
    if not (math.isfinite(args.step) and args.step > 0):
        raise UsageError(f"--step must be a finite number of mm > 0, got {args.step}")
    theta3_step = None
    if args.theta3_step is not None:
        low = math.degrees(W.MIN_THETA3_STEP)
        if not (math.isfinite(args.theta3_step) and low <= args.theta3_step <= 180):
            raise UsageError(f"--theta3-step must be within {low:g}..180 degrees, got {args.theta3_step}")
        theta3_step = math.radians(args.theta3_step)
    if args.export is not None and args.export != STDOUT and not args.export.lower().endswith(".ply"):
        raise UsageError(
            f"--export must name a .ply file (or - for standard output), got {shown(args.export)}"
        )
    outputs = plan_outputs(
        [Output("--export", args.export, binary=True, what="a PLY cloud")],
        inputs=[args.leg],
        force=args.force,
        stdout_for="--json" if args.json else None,
    )
    with outputs.people_on_stderr():
        return _run(args, theta3_step, outputs)


def _run(args: argparse.Namespace, theta3_step: float | None, outputs: Outputs) -> int:
    export = None if args.export is None else outputs.name("--export")
    leg = Leg.from_file(args.leg) if args.leg else Leg()
    readings = ("theta3", "channel3") if args.reading == "both" else (args.reading,)
    step = args.step * 1e-3
    try:
        results = {r: W.compute(leg, step=step, theta3_step=theta3_step, reading=r) for r in readings}
        conv = None
        if args.converge:
            conv = W.convergence(leg, step=step, theta3_step=theta3_step, reading=readings[0])
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    main = results[readings[0]]
    if export is not None:
        outputs.write("--export", W.ply_bytes(main))

    paper_ratio = W.PAPER_V_FREE_MM3 / W.PAPER_V_FIXED_MM3
    if args.json:
        record = {
            "v_fixed_mm3": rounded(main.v_fixed_mm3, "mm3"),
            "v_free_mm3": rounded(main.v_free_mm3, "mm3"),
            "step_mm": args.step,
            "ratio": rounded(main.ratio, "ratio"),
            "reading": readings[0],
            "theta3_step_deg": rounded(math.degrees(main.theta3_step), "deg"),
            "points_free": len(main.points_free),
            "readings": {
                r: {
                    "description": W.READINGS[r],
                    "v_fixed_mm3": rounded(ws.v_fixed_mm3, "mm3"),
                    "ratio": rounded(ws.ratio, "ratio"),
                }
                for r, ws in results.items()
            },
            "paper": {
                "v_fixed_mm3": W.PAPER_V_FIXED_MM3,
                "v_free_mm3": W.PAPER_V_FREE_MM3,
                "ratio": rounded(paper_ratio, "ratio"),
            },
            "convergence": None
            if conv is None
            else {
                "step_mm": args.step / 2,
                "v_fixed_mm3": rounded(conv.fine.v_fixed_mm3, "mm3"),
                "v_free_mm3": rounded(conv.fine.v_free_mm3, "mm3"),
                "change_fixed": rounded(conv.change_fixed, "ratio"),
                "change_free": rounded(conv.change_free, "ratio"),
                "converged_1pct": conv.converged,
            },
            "export": export,
        }
        print(dumps(record))
        return 0

    print(
        f"workspace of {leg.spec.name}: grid {_num(args.step)} mm, theta3 sampled every "
        f"{math.degrees(main.theta3_step):.3g} deg (narrower windows refined)"
    )
    print(f"  {'theta3 held fixed as':<34} {'V_fixed mm3':>12} {'V_free mm3':>12} {'ratio':>7}")
    for r, ws in results.items():
        ratio = f"{ws.ratio:.2f}" if math.isfinite(ws.ratio) else "-"
        print(f"  {W.READINGS[r]:<34} {ws.v_fixed_mm3:>12,.0f} {ws.v_free_mm3:>12,.0f} {ratio:>7}")
    print(
        f"  {'the paper':<34} {W.PAPER_V_FIXED_MM3:>12,.0f} {W.PAPER_V_FREE_MM3:>12,.0f} {paper_ratio:>7.2f}"
    )
    print(_NEITHER)
    if conv is not None:
        verdict = "converged to 1 %" if conv.converged else "NOT converged to 1 %: try a smaller --step"
        print(
            f"at {_num(args.step / 2)} mm: V_fixed {conv.fine.v_fixed_mm3:,.0f} ({conv.change_fixed:+.2%}), "
            f"V_free {conv.fine.v_free_mm3:,.0f} ({conv.change_free:+.2%}): {verdict}"
        )
    if export is not None:
        print(f"wrote {len(main.points_free)} points to {export} (metres, coloured by theta3)")
    return 0


def _num(x: float) -> str:
    return f"{x:g}"
