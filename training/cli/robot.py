"""``hfm info``, ``hfm sample``, ``hfm workspace``: the robot model, its limits and its regions."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from hfm_env import strict_json
from hfm_env.model import HFMParams, default_params
from training.cli.planning import planner_info


def robot_info(params: HFMParams | None = None) -> dict[str, Any]:
    """The robot's fields of ``hfm info --json`` (SI units; names are stable).

    Parameters
    ----------
    params : HFMParams, optional
        Robot parameters.

    Returns
    -------
    dict
        ``mjcf``, ``scene``, ``joints``, ``dh``, ``limits`` (``q_min``, ``q_max``,
        ``qd_max``, ``qdd_max``, ``tau_max``), ``v_max_ee``, ``masses``,
        ``robot_effective_mass``, ``contact_area_mm2``, ``body_region``, ``panel``
        (4 corners, in order around the rectangle).
    """
    prm = params or default_params()
    return {
        "mjcf": str(prm.mjcf),
        "scene": str(prm.scene),
        "joints": list(prm.joint_names),
        "dh": prm.dh,
        "limits": {k: getattr(prm, k).tolist() for k in ("q_min", "q_max", "qd_max", "qdd_max", "tau_max")},
        "v_max_ee": prm.v_max_ee,
        "masses": dict(prm.body_masses),
        "robot_effective_mass": prm.robot_effective_mass,
        "contact_area_mm2": prm.contact_area,
        "body_region": prm.body_region.name,
        "panel": prm.panel.corners().tolist(),
    }


def info() -> dict[str, Any]:
    """All fields of ``hfm info --json``: the robot's (:func:`robot_info`), then the planner's."""
    return {**robot_info(), **planner_info()}


def _print_info(info: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(strict_json.dumps(info, indent=2))
        return
    lim = info["limits"]
    deg = np.degrees
    print(f"HFM model   {info['mjcf']}")
    print(f"joints      {', '.join(info['joints'])}")
    print("DH (m)      " + ", ".join(f"{k} = {v:g}" for k, v in info["dh"].items()))
    rows = zip(info["joints"], lim["q_min"], lim["q_max"], lim["qd_max"], lim["qdd_max"], lim["tau_max"], strict=True)
    print(f"{'joint':10s} {'range (deg)':>16s} {'speed (deg/s)':>14s} {'accel (deg/s^2)':>16s} {'torque (Nm)':>12s}")
    for name, lo, hi, qd, qdd, tau in rows:
        print(f"{name:10s} {deg(lo):7.1f} .. {deg(hi):5.1f} {deg(qd):14.1f} {deg(qdd):16.1f} {tau:12.1f}")
    print("masses (kg) " + ", ".join(f"{k} {v:g}" for k, v in info["masses"].items() if v > 0))
    print(
        f"v_max_ee    {info['v_max_ee']:.4f} m/s (ISO/TS 15066, {info['body_region']}, "
        f"m_R = {info['robot_effective_mass']:g} kg, A = {info['contact_area_mm2']:g} mm^2)"
    )
    for key in planner_info():  # the planner's fields, after the robot's
        print(f"{key:11s} {info[key]}")
    print("panel SC    " + "; ".join("(" + ", ".join(f"{c:.3f}" for c in p) + ")" for p in info["panel"]))


def _cmd_sample(args: argparse.Namespace) -> int:
    from hfm_env.workspace import sample_configurations

    q = sample_configurations(args.region, args.n, args.seed)
    if args.json:
        print(strict_json.dumps(q.tolist()))
    else:
        print(f"{args.n} configurations from {args.region} (seed {args.seed}), rad:")
        for row in q:
            print("  " + "  ".join(f"{v: .6f}" for v in row))
    return 0


def _cmd_workspace(args: argparse.Namespace) -> int:
    from hfm_env.workspace import panel_ik_margin
    from training.figures.workspace import plot_workspace

    out = plot_workspace(args.out, n=args.n, seed=args.seed)
    margin = panel_ik_margin()
    print(
        f"wrote {out} ({args.n} samples, seed {args.seed}); SC IK margin to joint limits "
        f"{margin:.4f} rad ({np.degrees(margin):.1f} deg)"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``info``, ``sample`` and ``workspace`` to the ``hfm`` sub-parsers."""
    p = sub.add_parser("info", help="print the robot model, limits, panel area and the planner's settings")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=lambda a: _print_info(info(), a.json) or 0)

    p = sub.add_parser("sample", help="seeded configurations from SE (initial) or SC (objective)")
    p.add_argument("--region", choices=["SE", "SC"], required=True)
    p.add_argument("--n", type=int, default=10, help="number of configurations (default 10)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--json", action="store_true", help="print a JSON list of [q1, q2, q3] (rad)")
    p.set_defaults(func=_cmd_sample)

    p = sub.add_parser("workspace", help="draw Fig. 8: reachable set and control panel SC")
    p.add_argument("--out", required=True, help="image file to write, e.g. workspace.png")
    p.add_argument("--n", type=int, default=50_000, help="Monte Carlo samples (default 50000)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.set_defaults(func=_cmd_workspace)
