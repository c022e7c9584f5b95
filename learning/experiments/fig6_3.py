"""Fig. 6.3: the heteroscedastic model's accuracy as the batch size N grows (T = 20), point robot and ship.

For each N, N trajectories of T steps from starts drawn uniformly around the start (+-20 m, headings +-0.5 rad)
under a fixed initial policy, observed through eq. 6.11 noise; the model (Algorithm 8) is fitted on (o, a) -> o'.
Accuracy: the mean-squared error of its one-step mean predictions of the next position along a fixed noise-free
reference trajectory from the true dynamics (horizontal x, vertical y). The 6-DOF AUV (worlds/auv6.py, one-second
steps) under its initial clipped policy (ch6_setups) is the third world.
"""

from __future__ import annotations

import numpy as np

from ..hetero_gp import EMRule, HeteroscedasticGP
from ..worlds.auv6 import AUV6
from ..worlds.auv6 import START as A_START
from ..worlds.point import GOAL as P_GOAL
from ..worlds.point import START as P_START
from ..worlds.point import PointRobot
from ..worlds.ship import START as S_START
from ..worlds.ship import Ship, tiles
from .ch6_setups import SETUPS, auv_action
from .common import Claim, finish, parse
from .sweep import Trial, run_trials

T = 20
K_P, K_D, W_SHIP = 0.05, 0.5, 0.5


def point_policy(o: np.ndarray) -> np.ndarray:
    return np.array([-K_P * (o[0] - P_GOAL[0]) - K_D * o[1], -K_P * (o[2] - P_GOAL[2]) - K_D * o[3]])


def ship_policy(o: np.ndarray) -> np.ndarray:
    return np.array([W_SHIP * tiles(o).sum()])


def auv_policy(o: np.ndarray) -> np.ndarray:
    return auv_action(SETUPS["auv"].theta0, o)


WORLDS = {"point": (PointRobot, point_policy, P_START, (0, 2), [0, 1, 2, 3, 4, 5]),
          "ship": (Ship, ship_policy, S_START, (0, 1), [0, 1, 2, 3, 4]),
          "auv": (AUV6, auv_policy, A_START, (0, 1), SETUPS["auv"].groups)}


def reference(world: str) -> tuple[np.ndarray, np.ndarray]:
    cls, policy, start, _, _ = WORLDS[world]
    return cls(noise=False).rollout(policy, start, T)


def trial(job) -> dict:
    world, n_traj, seed, em_iter = job
    cls, policy, start, pos, groups = WORLDS[world]
    rng = np.random.default_rng(seed)
    env = cls(noise=True)
    X, Y = [], []
    for _ in range(n_traj):
        s0 = start.copy()
        s0[pos[0]] += rng.uniform(-20, 20)
        s0[pos[1]] += rng.uniform(-20, 20)
        if world == "ship":
            s0[2] += rng.uniform(-0.5, 0.5)
        x, y = env.rollout(policy, s0, T, seed=int(rng.integers(1 << 30)))
        X.append(x)
        Y.append(y)
    X, Y = np.concatenate(X), np.concatenate(Y)
    model = HeteroscedasticGP(groups, Y.shape[1], init_length=10.0, init_signal=10.0, init_noise=1.0,
                              em=EMRule(tol=0.05, max_iter=em_iter, start_iter=100 if em_iter > 1 else 15))
    model.fit(X, Y)
    Xr, Yr = reference(world)
    mean, _ = model.predict(Xr)
    mse = ((mean[:, list(pos)] - Yr[:, list(pos)]) ** 2).mean(0)
    return {"world": world, "N": n_traj, "seed": seed, "mse_x": float(mse[0]), "mse_y": float(mse[1])}


def main(argv: list[str] | None = None) -> list[Claim]:
    args = parse("fig6_3", argv, __doc__)
    ns, trials, em_iter = ([1, 2], 1, 1) if args.quick else ([1, 2, 5, 10, 15, 20], 3, 5)
    mode = f"{'quick' if args.quick else 'full'}, {trials} trials per N, EM cap {em_iter}"
    jobs = [(w, n, args.seed + 100 * k + n, em_iter) for w in WORLDS for n in ns for k in range(trials)]
    res, report = run_trials("fig6_3", trial, [Trial(j, seed=j[2]) for j in jobs], args.sweep)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(WORLDS), figsize=(14, 3.6))
    claims, rows = [], []
    for ax, w in zip(axes, WORLDS, strict=True):
        mx = [np.mean([r["mse_x"] for r in res if r["world"] == w and r["N"] == n]) for n in ns]
        my = [np.mean([r["mse_y"] for r in res if r["world"] == w and r["N"] == n]) for n in ns]
        ax.semilogy(ns, mx, "r-o", label="x (horizontal)")
        ax.semilogy(ns, my, "b-o", label="y (vertical)")
        ax.set_title(w)
        ax.set_xlabel("batch size N (trajectories of T = 20)")
        ax.set_ylabel("one-step MSE on the reference [m^2]")
        ax.legend(fontsize=8)
        rows += [[w, n, a, b] for n, a, b in zip(ns, mx, my, strict=True)]
        first, last = (mx[0] + my[0]) / 2, (mx[-1] + my[-1]) / 2
        claims.append(Claim(f"{w}: more trajectories give a more accurate model",
                            f"mean position MSE {first:.3g} m^2 at N={ns[0]} -> {last:.3g} m^2 at N={ns[-1]}",
                            last < first, mode))
        if not args.quick:
            k10 = ns.index(10)
            at10 = (mx[k10] + my[k10]) / 2
            claims.append(Claim(f"{w}: accuracy settles within about 10 trajectories",
                                f"MSE at N=10 {at10:.3g} vs N=20 {last:.3g} m^2", abs(at10 - last) <= 0.25 * at10,
                                mode))
    return finish("fig6_3", args.out, fig, ["world", "N", "mse_x", "mse_y"], rows, claims, [report])


if __name__ == "__main__":
    main()
