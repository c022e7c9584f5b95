"""Fig. 3.3: WGF policy evaluation on the CliffWalk with the 5% fall (section 3.8.2): the proximal loss per
gradient step, the squared value error per proximal step, and the learned particles against the returns.

The evaluated policy walks the short path (up, right x 11, down); from the cells above the cliff it slips in with
probability 0.05 and starts over, so the return from s_1 = (2, 0) is multi-modal (-12, then -100 per fall). The
targets are Monte Carlo: each outer proximal step (3.11) moves 16 particles towards 16 fresh sampled returns
(h = 0.5, eps = 0.01, at most 50 gradient steps, tolerance 1e-8). The true value is the mean of 4,000 returns.
"""

from __future__ import annotations

import numpy as np

from ..distributional.wgf import prox_step
from ..worlds.cliffwalk import CliffWalk


def policy_action(pos: tuple[int, int]) -> int:
    r, c = pos
    if r == 3 and c == 0:
        return 0
    if r == 2 and c < 11:
        return 1
    if c == 11:
        return 2
    return 2 if r < 2 else 1


def returns_from_s1(env: CliffWalk, n: int) -> np.ndarray:
    out = np.empty(n)
    for k in range(n):
        env.reset()
        env.pos = (2, 0)
        total = 0.0
        while True:
            _, r, done, trunc, _ = env.step(policy_action(env.pos))
            total += r
            if done or trunc:
                break
        out[k] = total
    return out


def trial(job) -> dict:
    """One WGF run of `outer` proximal steps against Monte Carlo targets (the figure is one trial)."""
    outer, max_steps, n_true, seed = job
    env = CliffWalk("fall")
    env.reset(seed=seed)
    truth = returns_from_s1(env, n_true)
    v_true = float(truth.mean())
    rng = np.random.default_rng(seed)
    z = -12.0 + 1e-3 * rng.standard_normal(16)
    losses, errors, loss_first, loss_last = [], [(z.mean() - v_true) ** 2], [], []
    for _ in range(outer):
        tz = returns_from_s1(env, 16)
        res = prox_step(z, tz, h=0.5, eps=1e-2, max_steps=max_steps, tol=1e-8)
        losses += res.losses
        loss_first.append(res.losses[0])
        loss_last.append(res.losses[-1])
        z = res.z
        errors.append(float((z.mean() - v_true) ** 2))
    return {"losses": losses, "errors": errors, "loss_first": loss_first, "loss_last": loss_last, "z": z,
            "truth": truth, "v_true": v_true}


def main(argv: list[str] | None = None) -> list:
    """The figure: its sweep, claim table and drawing (figures/fig3_3.py, outside this trial's code hash)."""
    from .figures import fig3_3 as figure

    return figure.main(argv)


if __name__ == "__main__":
    main()
