"""A learned baseline (beyond the paper): Stable-Baselines3 PPO and SAC on SpaceCaptureRandom-v0.

Both train with SB3's default hyperparameters (``--log-std-init`` changes the initial
exploration noise of both) on ``SpaceCaptureRandom-v0`` with
``normalize_actions=True`` (``Box(-1, 1)`` mapped onto the motors' range) and
``torque_limit`` [N m] per motor (default 50, 300, 75, 150, 75 for roll, pitch, yaw, arm
joint 1 and 2: about 1.3-1.5x CLIK's largest peak per motor over the random suite and the
paper's scenarios, 32, 287, 55, 112 and 50 N m; the table's ``peak torque`` column shows
each policy's on the evaluation seeds), for a stated budget of environment steps, from
one seed. The script prints, for each learner, the fraction of its training episodes that
diverged, collided or violated a joint limit, then evaluates every policy -- PPO and SAC
(deterministic actions), CLIK and FIS+CLIK (the shipped default Lambda) -- on the same
held-out seeds of the same env (seeds from ``--eval-seed``, never drawn in training, which
starts at ``--seed``) through :func:`space_capture.rollout.rollout`: capture rate (the env's
capture test), episodes with a collision, a joint-limit violation or a divergence, the
median J (eq. 34, the effort of the episode) and the largest torque per motor.

Needs the ``[rl]`` extra: ``pip install -e ".[rl]"``. Usage:

    python benchmarks/rl_baseline.py [--ppo-steps 20000] [--sac-steps 10000] [--suite random]
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

import gymnasium as gym
import numpy as np

import space_capture  # noqa: F401  (registers the envs)
from space_capture.controllers import make_controller
from space_capture.rollout import rollout


class PolicyController:
    """An SB3 policy as a torque controller for :func:`rollout` (obs -> torques [N m])."""

    def __init__(self, name: str, model, env):
        self.name, self.model, self.base = name, model, env.unwrapped

    def reset(self, scenario) -> None:
        pass

    def __call__(self, obs) -> np.ndarray:
        action, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
        return self.base.torque_from_action(np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0))


def make_env(args, seed_offset: int = 0):
    env = gym.make("SpaceCaptureRandom-v0", suite=args.suite, normalize_actions=True, torque_limit=args.torque_limit)
    env.reset(seed=args.seed + seed_offset)
    return env


def episode_counter():
    """An SB3 callback that counts finished training episodes and their failures."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Counter(BaseCallback):
        def __init__(self):
            super().__init__()
            self.episodes = self.diverged = self.collided = self.violated = 0
            self._bad = None

        def _on_step(self) -> bool:
            infos, dones = self.locals["infos"], self.locals["dones"]
            if self._bad is None:
                self._bad = [[False, False] for _ in infos]
            for k, (info, done) in enumerate(zip(infos, dones, strict=True)):
                self._bad[k][0] |= bool(info.get("collided", False))
                self._bad[k][1] |= bool(info.get("joint_limit_violated", False))
                if done:
                    self.episodes += 1
                    self.diverged += bool(info.get("diverged", False))
                    self.collided += self._bad[k][0]
                    self.violated += self._bad[k][1]
                    self._bad[k] = [False, False]
            return True

    return Counter()


def train(kind: str, steps: int, args):
    import torch
    from stable_baselines3 import PPO, SAC

    torch.set_num_threads(args.threads)
    env = make_env(args)
    cls = PPO if kind == "ppo" else SAC
    kwargs = {} if args.log_std_init is None else {"policy_kwargs": {"log_std_init": args.log_std_init}}
    model = cls("MlpPolicy", env, seed=args.seed, verbose=0, device="cpu", **kwargs)
    counter = episode_counter()
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=counter)
    wall = time.perf_counter() - t0
    n = max(counter.episodes, 1)
    print(
        f"{kind.upper()}: {model.num_timesteps} steps in {wall:.0f} s, {counter.episodes} training episodes: "
        f"diverged {counter.diverged} ({100 * counter.diverged / n:.1f} %), collided {counter.collided} "
        f"({100 * counter.collided / n:.1f} %), joint limit {counter.violated} ({100 * counter.violated / n:.1f} %)",
        flush=True,
    )
    return PolicyController(kind, model, env)


def _peaks(results) -> np.ndarray:
    """The largest |tau| of each motor over the episodes [N m]."""
    return np.max([np.abs(r.tau).max(axis=0, initial=0.0) for r in results], axis=0)


def evaluate(controllers, args) -> list[str]:
    env = make_env(args)
    seeds = range(args.eval_seed, args.eval_seed + args.eval_episodes)
    rows = [
        "| policy | episodes | captured | collided | limit | diverged | J median | J IQR (25-75 %) "
        "| peak torque [N m] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for ctrl in controllers:
        results = []
        for s in seeds:
            env.reset(seed=s)  # draws the held-out tumble of seed s
            results.append(rollout(env, ctrl, scenario=env.unwrapped.scenario, catch_errors=True))
        n = len(results)
        J = np.array([r.J for r in results])
        q1, med, q3 = np.percentile(J, [25, 50, 75])
        rows.append(
            f"| {ctrl.name} | {n} | {sum(r.captured for r in results)}/{n} | "
            f"{sum(r.collided for r in results)} | {sum(r.joint_limit_violated for r in results)} | "
            f"{sum(r.diverged for r in results)} | {med:.1f} | {q1:.1f}-{q3:.1f} | "
            f"{', '.join(f'{v:.0f}' for v in _peaks(results))} |"
        )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ppo-steps", type=int, default=20_000, help="PPO's budget [env steps]")
    ap.add_argument("--sac-steps", type=int, default=10_000, help="SAC's budget [env steps]")
    ap.add_argument(
        "--suite",
        default="random",
        choices=("random", "envelope"),
        help="SpaceCaptureRandom-v0's suite: 'random' (5 s feasible tumbles) or 'envelope' (30 s)",
    )
    ap.add_argument(
        "--torque-limit",
        default="50,300,75,150,75",
        help="the motors' range [N m]: one number or 5, comma-separated (paper order)",
    )
    ap.add_argument("--seed", type=int, default=0, help="training seed (SB3 and the env's first reset)")
    ap.add_argument("--eval-seed", type=int, default=10_000, help="first held-out seed")
    ap.add_argument("--eval-episodes", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    ap.add_argument(
        "--log-std-init",
        type=float,
        default=None,
        help="initial log std of the Gaussian policies (default: SB3's, 0 for PPO, -3 for SAC)",
    )
    args = ap.parse_args(argv)
    try:
        limits = [float(v) for v in args.torque_limit.split(",")]
    except ValueError:
        print(f"rl_baseline: --torque-limit={args.torque_limit!r} must be 1 or 5 numbers [N m]", file=sys.stderr)
        return 2
    args.torque_limit = limits[0] if len(limits) == 1 else limits
    for key in ("ppo_steps", "sac_steps", "eval_episodes", "threads"):
        if getattr(args, key) < 0 or (key in ("eval_episodes", "threads") and getattr(args, key) < 1):
            print(f"rl_baseline: --{key.replace('_', '-')}={getattr(args, key)!r} is out of range", file=sys.stderr)
            return 2
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        print('rl_baseline: needs the [rl] extra: pip install -e ".[rl]"', file=sys.stderr)
        return 2
    logging.getLogger("space_capture.mujoco").setLevel(logging.ERROR)  # divergences are counted
    print(
        f"SpaceCaptureRandom-v0, suite={args.suite}, normalize_actions=True, torque_limit={args.torque_limit} N m, "
        f"seed {args.seed}; evaluation on seeds {args.eval_seed}..{args.eval_seed + args.eval_episodes - 1}",
        flush=True,
    )
    learned = [
        train(kind, steps, args) for kind, steps in (("ppo", args.ppo_steps), ("sac", args.sac_steps)) if steps > 0
    ]
    baselines = [make_controller("clik"), make_controller("fis-clik")]
    print("\n".join(evaluate(learned + baselines, args)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
