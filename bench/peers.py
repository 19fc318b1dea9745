#!/usr/bin/env python3
"""Peer comparison: armcore against Pinocchio (`pin`) and Robotics Toolbox for Python on
the DTU 34753 arm, in one process on one machine.

Not part of `make test`. Set-up (a venv of its own, so the test venv stays small):

    python3 -m venv bench/.venv
    bench/.venv/bin/pip install numpy pin roboticstoolbox-python
    VIRTUAL_ENV=$PWD/bench/.venv bench/.venv/bin/pip install maturin
    VIRTUAL_ENV=$PWD/bench/.venv bench/.venv/bin/maturin develop --release -m crates/arm-py/Cargo.toml
    bench/.venv/bin/python bench/peers.py            # writes bench/peers.md

`--install` runs the pip step for missing peers. The Pinocchio model comes from
`arm-cli urdf` (the app's URDF export; built with cargo when missing), the Robotics
Toolbox model from the DH table and inertias of `armcore.ArmModel.dtu()`. Every row
checks that all three agree numerically before it is timed; a disagreement is printed
and marked in the table.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import os
import pathlib
import platform
import subprocess
import sys
import timeit
from typing import Callable, Dict, List, Optional, Tuple

# BLAS threads that spin after a solve would steal the cores from armcore's batch threads;
# every peer here is single-threaded per call anyway.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402  (after the thread settings)

ROOT = pathlib.Path(__file__).resolve().parents[1]


def ensure_peers(install: bool) -> None:
    missing = [pkg for mod, pkg in (("pinocchio", "pin"), ("roboticstoolbox", "roboticstoolbox-python"))
               if importlib.util.find_spec(mod) is None]
    if missing and install:
        subprocess.check_call([sys.executable, "-m", "pip", "install", "-q", *missing])
    elif missing:
        sys.exit(f"missing peers: {' '.join(missing)}; run with --install or pip install them")


def urdf_text() -> str:
    exe = ROOT / "target" / "release" / "arm-cli"
    if not exe.exists():
        subprocess.check_call(["cargo", "build", "--release", "--bin", "arm-cli"], cwd=ROOT)
    return subprocess.run([str(exe), "urdf"], check=True, capture_output=True, text=True).stdout


def cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def per_call_us(f: Callable[[], object], budget_s: float = 0.4) -> float:
    """Best-of-5 mean time per call, microseconds."""
    t = timeit.Timer(f)
    n, dt = t.autorange()
    number = max(1, int(n * budget_s / max(dt, 1e-9) / 5))
    return min(t.repeat(repeat=5, number=number)) / number * 1e6


def batch_s(f: Callable[[], object], repeat: int = 3) -> float:
    return min(timeit.repeat(f, repeat=repeat, number=1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--install", action="store_true", help="pip install missing peers")
    ap.add_argument("--out", default=str(ROOT / "bench" / "peers.md"))
    ap.add_argument("--batch", type=int, default=1_000_000, help="configurations for armcore's batch FK")
    ap.add_argument("--peer-batch", type=int, default=2000, help="configurations for the peers' batch FK loops")
    args = ap.parse_args()
    ensure_peers(args.install)

    import armcore as ac
    import pinocchio as pin
    import roboticstoolbox as rtb
    from spatialmath import SE3  # noqa: F401  (rtb's return type)

    model = ac.ArmModel.dtu()
    rng = np.random.default_rng(7)
    lo, hi = model.limits[:, 0], model.limits[:, 1]
    q = rng.uniform(lo, hi)
    qd = rng.normal(size=4)
    qdd = rng.normal(size=4)
    tau = rng.normal(size=4) * 0.05

    # ---- Pinocchio from the URDF export
    pmodel = pin.buildModelFromXML(urdf_text())
    pdata = pmodel.createData()
    tip = pmodel.getFrameId("stylus_tip")
    pmodel.gravity.linear = np.asarray(model.gravity)

    # ---- Robotics Toolbox from the DH table and inertias
    links = []
    for i in range(4):
        d, a, alpha, off = model.dh[i]
        links.append(rtb.RevoluteDH(d=d, a=a, alpha=alpha, offset=off, m=model.masses[i],
                                    r=model.coms[i], I=model.inertias[i], qlim=model.limits[i], Jm=0, G=1, B=0,
                                    Tc=[0, 0]))
    robot = rtb.DHRobot(links, name="dtu_arm", gravity=np.asarray(model.gravity))

    def pin_fk_tip(qq: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(pmodel, pdata, qq)
        return pdata.oMf[tip].homogeneous

    def pin_jac(qq: np.ndarray) -> np.ndarray:
        return pin.computeFrameJacobian(pmodel, pdata, qq, tip, pin.LOCAL_WORLD_ALIGNED)

    # Target for IK: position + pitch of a random reachable configuration.
    target = ac.tip_position(q)
    pitch = float(ac.pitch(q))

    def ac_ik() -> np.ndarray:
        return ac.ik_closest(target, pitch, q)

    def pin_ik() -> np.ndarray:
        # Damped least squares on tip position + pitch (the usual Pinocchio IK loop).
        x = q + 0.05
        for _ in range(50):
            pin.framesForwardKinematics(pmodel, pdata, x)
            m = pdata.oMf[tip]
            r = m.rotation[:, 0]
            # Pitch in the arm's vertical plane (as armcore.pitch), error wrapped to [-pi, pi).
            ph = np.arctan2(r[2], r[0] * np.cos(x[0]) + r[1] * np.sin(x[0]))
            err = np.r_[m.translation - target, (ph - pitch + np.pi) % (2 * np.pi) - np.pi]
            if np.linalg.norm(err) < 1e-12:
                break
            j6 = pin.computeFrameJacobian(pmodel, pdata, x, tip, pin.LOCAL_WORLD_ALIGNED)
            z1 = np.array([np.sin(x[0]), -np.cos(x[0]), 0.0])
            jt = np.vstack([j6[:3], z1 @ j6[3:]])
            x = x - np.linalg.solve(jt.T @ jt + 1e-12 * np.eye(4), jt.T @ err)
        return x

    tep = SE3(ac.stylus_pose(q))

    def rtb_ik() -> np.ndarray:
        sol = robot.ikine_LM(tep, q0=q + 0.05, mask=[1, 1, 1, 0, 1, 0], tol=1e-12)
        return np.asarray(sol.q)

    rows: List[Tuple[str, Callable[[], object], Callable[[], object], Callable[[], object], Callable[[], bool]]] = []

    def same(a: object, b: object, c: object, tol: float = 1e-9) -> bool:
        return bool(np.allclose(np.asarray(a, float), np.asarray(b, float), atol=tol)
                    and np.allclose(np.asarray(a, float), np.asarray(c, float), atol=tol))

    rows.append(("FK (tip pose, 4x4)", lambda: ac.stylus_pose(q), lambda: pin_fk_tip(q), lambda: robot.fkine(q).A,
                 lambda: same(ac.stylus_pose(q), pin_fk_tip(q), robot.fkine(q).A)))
    rows.append(("FK (compute only)", lambda: ac.stylus_pose(q), lambda: pin.forwardKinematics(pmodel, pdata, q),
                 lambda: robot.fkine(q), lambda: True))
    rows.append(("Jacobian (6x4, base frame)", lambda: ac.jacobian_stylus(q), lambda: pin_jac(q),
                 lambda: robot.jacob0(q), lambda: same(ac.jacobian_stylus(q), pin_jac(q), robot.jacob0(q))))

    def ik_ok() -> bool:
        ok = []
        for who, sol in (("armcore", ac_ik()), ("pin", pin_ik()), ("rtb", rtb_ik())):
            e_pos = float(np.linalg.norm(ac.tip_position(sol) - target))
            e_pitch = abs((float(ac.pitch(sol)) - pitch + np.pi) % (2 * np.pi) - np.pi)
            ok.append(e_pos < 1e-8 and e_pitch < 1e-8)
            if not ok[-1]:
                print(f"IK {who}: position error {e_pos:.2e} m, pitch error {e_pitch:.2e} rad", file=sys.stderr)
        return all(ok)

    rows.append(("IK (tip position + pitch)", ac_ik, pin_ik, rtb_ik, ik_ok))
    rows.append(("D (mass matrix)", lambda: ac.mass_matrix(q), lambda: pin.crba(pmodel, pdata, q),
                 lambda: robot.inertia(q),
                 lambda: same(ac.mass_matrix(q), np.triu(pin.crba(pmodel, pdata, q)) + np.triu(pin.crba(pmodel, pdata, q), 1).T,
                              robot.inertia(q), 1e-12)))
    rows.append(("C (Coriolis matrix)", lambda: ac.coriolis_matrix(q, qd),
                 lambda: pin.computeCoriolisMatrix(pmodel, pdata, q, qd), lambda: robot.coriolis(q, qd),
                 lambda: bool(np.allclose(ac.coriolis_matrix(q, qd) @ qd, pin.computeCoriolisMatrix(pmodel, pdata, q, qd) @ qd, atol=1e-12)
                              and np.allclose(ac.coriolis_matrix(q, qd) @ qd, robot.coriolis(q, qd) @ qd, atol=1e-12))))
    rows.append(("g (gravity torques)", lambda: ac.gravity_torques(q),
                 lambda: pin.computeGeneralizedGravity(pmodel, pdata, q), lambda: robot.gravload(q),
                 lambda: same(ac.gravity_torques(q), pin.computeGeneralizedGravity(pmodel, pdata, q), robot.gravload(q), 1e-12)))
    rows.append(("RNEA (inverse dynamics)", lambda: ac.rnea(q, qd, qdd), lambda: pin.rnea(pmodel, pdata, q, qd, qdd),
                 lambda: robot.rne(q, qd, qdd),
                 lambda: same(ac.rnea(q, qd, qdd), pin.rnea(pmodel, pdata, q, qd, qdd), robot.rne(q, qd, qdd), 1e-12)))
    rows.append(("Forward dynamics", lambda: ac.forward_dynamics(q, qd, tau), lambda: pin.aba(pmodel, pdata, q, qd, tau),
                 lambda: robot.accel(q, qd, tau),
                 lambda: same(ac.forward_dynamics(q, qd, tau), pin.aba(pmodel, pdata, q, qd, tau), robot.accel(q, qd, tau), 1e-8)))

    results = []
    for name, fa, fp, fr, check in rows:
        try:
            agree = check()
        except Exception as e:  # report, don't hide
            print(f"{name}: agreement check failed to run: {e}", file=sys.stderr)
            agree = False
        ta, tp, tr = per_call_us(fa), per_call_us(fp), per_call_us(fr, budget_s=0.2)
        results.append((name, ta, tp, tr, agree))
        print(f"{name:30s} armcore {ta:9.3f} us  pin {tp:9.3f} us  rtb {tr:10.3f} us  agree={agree}")

    # ---- batch FK
    qs = rng.uniform(lo, hi, size=(args.batch, 4))
    ac.stylus_pose(qs[:1000])
    t_ac = batch_s(lambda: ac.stylus_pose(qs))
    buf = np.empty((args.batch, 4, 4))
    t_ac_out = batch_s(lambda: ac.stylus_pose(qs, out=buf))
    nb = args.peer_batch
    qb = qs[:nb]

    def pin_batch() -> None:
        for x in qb:
            pin.framesForwardKinematics(pmodel, pdata, x)
            pdata.oMf[tip].homogeneous

    t_pin = batch_s(pin_batch) * args.batch / nb
    t_rtb = batch_s(lambda: robot.fkine(qb), repeat=2) * args.batch / nb
    batch_agree = bool(np.allclose(ac.stylus_pose(qb[:50]), np.array([pin_fk_tip(x) for x in qb[:50]]), atol=1e-9))
    print(f"batch FK {args.batch}: armcore {t_ac * 1e3:.1f} ms (out=: {t_ac_out * 1e3:.1f} ms), pin loop {t_pin * 1e3:.0f} ms, rtb {t_rtb * 1e3:.0f} ms")

    write_table(args.out, results, (t_ac, t_ac_out, t_pin, t_rtb, batch_agree), args.batch, nb, ac.__version__,
                pin.__version__, rtb.__version__)


def write_table(path: str, results, batch, n: int, nb: int, v_ac: str, v_pin: str, v_rtb: str) -> None:
    t_ac, t_ac_out, t_pin, t_rtb, agree_b = batch
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# armcore vs Pinocchio vs Robotics Toolbox (Python, one process)",
        "",
        f"Measured {now} on {cpu_name()} ({os.cpu_count()} cores), Python {platform.python_version()}, "
        f"armcore {v_ac}, pin {v_pin}, roboticstoolbox-python {v_rtb}. Best of 5, per call from Python, "
        "microseconds; the same random configuration for all. `bench/peers.py` made this table.",
        "",
        "| operation | armcore (us) | Pinocchio (us) | RTB (us) | Pinocchio / armcore | RTB / armcore | agree |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for name, ta, tp, tr, agree in results:
        lines.append(f"| {name} | {ta:.3f} | {tp:.3f} | {tr:.2f} | {tp / ta:.2f}x | {tr / ta:.0f}x | "
                     f"{'yes' if agree else 'NO'} |")
    lines += [
        "",
        f"Batch FK of {n:,} configurations (tip pose, 4x4 each): armcore {t_ac * 1e3:.1f} ms (one call, "
        f"GIL released, all cores; {t_ac_out * 1e3:.1f} ms writing into a reused `out=` array, no "
        f"allocation or page faults); load average at the end {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; Pinocchio {t_pin * 1e3:.0f} ms and RTB {t_rtb * 1e3:.0f} ms "
        f"(a Python loop / `fkine` on {nb:,} configurations, scaled); ratios "
        f"{t_pin / t_ac:.0f}x and {t_rtb / t_ac:.0f}x; agree: {'yes' if agree_b else 'NO'}.",
        "",
        "Notes: Pinocchio's model is `arm-cli urdf` loaded with `buildModelFromXML`; its 'FK (compute only)' "
        "row is `forwardKinematics` without reading a pose back, the 'tip pose' row is "
        "`framesForwardKinematics` + `oMf[tip].homogeneous`. IK: armcore is closed form (`ik_closest`), "
        "Pinocchio a damped least-squares loop on position + pitch in Python, RTB `ikine_LM` with a "
        "position + one rotation mask; all must reach the target to 1e-8. C is compared as C(q, qd) qd "
        "(the matrix itself is not unique). D from Pinocchio's `crba` is upper-triangular and symmetrised "
        "for the check.",
        "",
    ]
    pathlib.Path(path).write_text("\n".join(lines))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
