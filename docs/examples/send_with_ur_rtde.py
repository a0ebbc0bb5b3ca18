"""Play a motion exported by ``hatraj export --format json`` on a UR robot with ur_rtde.

    pip install ur_rtde
    hatraj plan scenes.jsonl --rate 125 --out results.jsonl       # 125 Hz: CB3; 500: e-Series
    hatraj export results.jsonl --format json --scene-id ID --out motion.json
    python docs/examples/send_with_ur_rtde.py motion.json --robot-ip 192.168.1.10

It moves to the first point with ``moveJ``, then streams every point with ``servoJ`` at the
motion's own period (the rate it was planned at), keeping the controller's timing with
``initPeriod`` / ``waitPeriod``. Try it first on URSim. Nothing here checks the scene: plan
with the human where the robot will meet them, and keep the protective stop armed.
"""

from __future__ import annotations

import argparse
import json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("motion", help="JointTrajectory JSON of `hatraj export --format json`")
    ap.add_argument("--robot-ip", required=True)
    ap.add_argument("--lookahead", type=float, default=0.1, help="s, 0.03-0.2")
    ap.add_argument("--gain", type=float, default=300.0, help="100-2000")
    args = ap.parse_args()
    with open(args.motion) as f:
        jt = json.load(f)
    points = jt["points"]
    times = [p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in points]
    period = (times[-1] - times[0]) / max(len(times) - 1, 1)

    import rtde_control  # ur_rtde

    ctrl = rtde_control.RTDEControlInterface(args.robot_ip)
    try:
        ctrl.moveJ(points[0]["positions"], 1.05, 1.4)  # rad/s, rad/s^2: UR's movej defaults
        for p in points[1:]:
            t0 = ctrl.initPeriod()
            ctrl.servoJ(p["positions"], 0.0, 0.0, period, args.lookahead, args.gain)
            ctrl.waitPeriod(t0)
        ctrl.servoStop()
    finally:
        ctrl.stopScript()


if __name__ == "__main__":
    main()
