"""An outlier soak: the online identifier with the consistent mechanism, glitches on a schedule.

``python -m benchmarks.soak [--minutes 10] [--every 500]``: ``HonuIdentifier`` with a
consistent ``MechanismHONU`` of the torsional pendulum (fitted on 3,000 random-step
samples) and RLS, stepped under random held torques; every ``--every`` samples one
measurement is replaced by a glitch of 1e3, 1e6 or 1e300 rad in turn. Prints a line a
minute: samples, glitches injected and refused as outliers, updates made, the largest
prediction error of the last minute outside the glitches, the resident memory. Passes
(exit 0) when no prediction turned non-finite, the updates never stopped (every minute
adds some) and the memory grew by less than 50 MB after the first minute.
"""

from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np

import honu_gym
from agents import RLS, HonuIdentifier, MechanismHONU

GLITCHES = (1e3, 1e6, 1e300)


class Glitches(gymnasium.ObservationWrapper):
    """Every ``every``-th observation replaced by the next glitch value (all entries)."""

    def __init__(self, env: gymnasium.Env, every: int) -> None:
        super().__init__(env)
        self.every, self.count, self.injected = every, 0, 0
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, env.observation_space.shape)

    def observation(self, obs):
        """``obs``, or the next glitch on every ``every``-th call."""
        self.count += 1
        if self.count % self.every:
            return obs
        self.injected += 1
        return np.full_like(obs, GLITCHES[(self.injected - 1) % len(GLITCHES)])


def resident_mb() -> float:
    """The resident memory of this process (MB), from /proc (0 where there is none)."""
    try:
        with open("/proc/self/statm", encoding="ascii") as handle:
            return int(handle.read().split()[1]) * 4096 / 1e6
    except OSError:
        return 0.0


def main(argv: list[str] | None = None) -> int:
    """Run the soak; print a line a minute; exit 1 on a freeze, a NaN or a leak."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--every", type=int, default=500, help="samples between glitches")
    args = parser.parse_args(argv)
    plant = "honu_gym/TorsionalPendulum-v0"
    rec = honu_gym.record(plant, "steps", 3000, seed=0, amplitude=2 / 3)
    unit = MechanismHONU(0.05)
    unit.fit(rec.u, rec.y)
    glitched = Glitches(gymnasium.make(plant, max_episode_steps=None), args.every)
    env = HonuIdentifier(glitched, unit, RLS(lam=0.999))
    env.reset(seed=1)
    rng = np.random.default_rng(2)
    action, left = np.zeros(1), 0
    start = last = time.perf_counter()
    samples, outliers, worst, bad, minutes = 0, 0, 0.0, 0, []
    first_mb, updates_before = None, 0
    while time.perf_counter() - start < 60 * args.minutes:
        if left == 0:
            action, left = rng.uniform(-1, 1, 1), int(rng.integers(10, 31))
        _, _, _, _, info = env.step(action)
        left -= 1
        samples += 1
        ident = info["identifier"]
        outliers = int(ident.get("outliers", outliers))
        if ident.get("ready") and not ident.get("outlier") and glitched.count % args.every:
            error = np.abs(np.asarray(ident["error"], dtype=float))
            if not np.all(np.isfinite(error)):
                bad += 1
            else:
                worst = max(worst, float(error.max()))
        if time.perf_counter() - last >= 60:
            last = time.perf_counter()
            mb, updates = resident_mb(), int(ident["n_updates"])
            first_mb = mb if first_mb is None else first_mb
            minutes.append((updates - updates_before, mb))
            print(
                f"{len(minutes)} min: {samples} samples, {glitched.injected} glitches, "
                f"{outliers} refused as outliers, {updates} updates (+{updates - updates_before}), "
                f"worst error {worst:.3g} rad, {bad} non-finite, {mb:.0f} MB",
                flush=True,
            )
            updates_before, worst = updates, 0.0
    frozen = any(added == 0 for added, _ in minutes)
    grew = (minutes[-1][1] - first_mb) if minutes else 0.0
    ok = not frozen and bad == 0 and grew < 50
    print(
        f"{'passed' if ok else 'FAILED'}: frozen {frozen}, non-finite {bad}, memory +{grew:.1f} MB"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
