"""A learned baseline: PPO (Stable-Baselines3) on the v1 escort envs, evaluated on held-out seeds beside the
zero, random and classical policies (the optional extra ``rl``: ``pip install -e ".[rl]"``).

Run:  python benchmarks/train_rl.py [--modes velocity force residual] [--steps 1000000] [--envs 8]
                                    [--seed 0] [--out rl_runs] [--eval-seeds 20] [--evaluate-only]
                                    [--log-std-init X] [--normalize] [--action-scale S] [--gamma G]

The last four change PPO's training (SB3's defaults otherwise): the initial exploration, VecNormalize of the
observation and reward, a policy acting in a fraction S of the action range, the discount. They are saved
with the policy (``policy_{mode}.json``, ``vecnormalize_{mode}.pkl``), so ``--evaluate-only`` evaluates it as
trained.

Per mode, one training of ``--steps`` env steps:

- ``velocity``: the policy is the outer layer on ``nsb_mujoco/Escort2D-v1`` (IRPD-SMC tracks its velocities);
  compared with the NSB layer's velocities (``nsb``).
- ``force``: the policy is the inner layer on ``Escort2D-v1`` (the NSB reference in its observation); compared
  with IRPD-SMC and PD-SMC as force policies.
- ``residual``: the policy adds at most 0.2 × 10 N to IRPD-SMC's force on ``saturated_2d_v1`` (±10 N actuators,
  where IRPD-SMC as printed ends tens of metres off); compared with IRPD-SMC alone (the zero residual) and
  PD-SMC.

Writes, in ``--out``: ``ppo_{mode}.zip`` (the policy), ``monitor_{mode}/`` (SB3's per-episode log),
``learning_curve_{mode}.png``, ``eval_{mode}.json`` (every evaluated episode) and ``table.md`` (the table of
all modes run: mean return ± standard error over the held-out seeds, success rate, medians of the metrics,
steps trained and wall time). This is a script, not a test.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from pathlib import Path

import numpy as np

import nsb_mujoco  # noqa: F401 (registers the ids)
from nsb_mujoco.envs.evaluate import HELD_OUT_SEEDS, TABLE_METRICS, evaluate, summarize

MODES = {
    # mode: (env id, env keywords, the policies it is compared with)
    "velocity": ("nsb_mujoco/Escort2D-v1", {"action_mode": "velocity"}, ("nsb", "zero", "random")),
    "force": ("nsb_mujoco/Escort2D-v1", {"action_mode": "force"}, ("irpd_smc", "pd_smc", "zero", "random")),
    "residual": ("nsb_mujoco/Escort-v1", {"scenario": "saturated_2d_v1", "action_mode": "residual"},
                 ("zero", "random")),
}
# the policy's initial exploration, log σ of its Gaussian actions (SB3's default 0: σ = 1, the whole action range)
LOG_STD_INIT = {"velocity": 0.0, "force": 0.0, "residual": 0.0}
# whether the training normalises observation and reward (VecNormalize)
NORMALIZE = {"velocity": False, "force": False, "residual": False}


class ScaledAction:
    """The policy's action in [−1, 1] times ``scale`` before it reaches the env (a smaller action range to learn
    in: ``--action-scale``); part of the learned policy, so its evaluation scales the same way."""

    def __new__(cls, env, scale: float):
        import gymnasium as gym

        class Scaled(gym.ActionWrapper):
            def action(self, action):
                return (np.asarray(action) * scale).astype(env.action_space.dtype)

        return Scaled(env)


def train(mode: str, steps: int, envs: int, seed: int, out: Path, log_std_init: float, normalize: bool,
          action_scale: float = 1.0, gamma: float = 0.99):
    """One PPO training; with ``normalize``, SB3's VecNormalize (running means of the observation and of the
    return's scale), whose statistics are saved beside the policy (``vecnormalize_{mode}.pkl``); the action
    scale is saved in ``policy_{mode}.json``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    env_id, kwargs, _ = MODES[mode]
    venv = make_vec_env(env_id, n_envs=envs, seed=seed, env_kwargs=kwargs, monitor_dir=str(out / f"monitor_{mode}"),
                        wrapper_class=None if action_scale == 1.0 else ScaledAction,
                        wrapper_kwargs=None if action_scale == 1.0 else {"scale": action_scale})
    (out / f"policy_{mode}.json").write_text(json.dumps({"action_scale": action_scale, "normalize": normalize,
                                                          "log_std_init": log_std_init, "gamma": gamma}) + "\n")
    if normalize:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=gamma)
    model = PPO("MlpPolicy", venv, seed=seed, verbose=0, n_steps=1024, batch_size=256, gamma=gamma,
                gae_lambda=0.95, learning_rate=3e-4, ent_coef=0.0, device="cpu",
                policy_kwargs={"log_std_init": log_std_init})
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - start
    model.save(out / f"ppo_{mode}")
    stats = out / f"vecnormalize_{mode}.pkl"
    if normalize:
        venv.save(str(stats))
    elif stats.exists():  # an earlier training's, which this policy never saw
        stats.unlink()
    venv.close()
    return learned_policy(model, venv if normalize else None, action_scale), wall


def learned_policy(model, normalizer=None, action_scale: float = 1.0):
    """The trained policy as evaluate() takes it: the model, or obs → its deterministic action through the
    training's observation statistics and action scale."""
    if normalizer is None and action_scale == 1.0:
        return model
    if normalizer is not None:
        normalizer.training = False
    normalize = (lambda obs: obs) if normalizer is None else normalizer.normalize_obs
    return lambda obs: action_scale * model.predict(normalize(obs), deterministic=True)[0]


def load_policy(mode: str, out: Path):
    """ppo_{mode}.zip in ``out`` (and its vecnormalize_{mode}.pkl where the training normalised)."""
    import pickle

    from stable_baselines3 import PPO

    model = PPO.load(out / f"ppo_{mode}", device="cpu")
    settings = out / f"policy_{mode}.json"
    trained = json.loads(settings.read_text()) if settings.exists() else {}
    scale = trained.get("action_scale", 1.0)
    stats = out / f"vecnormalize_{mode}.pkl"
    if not trained.get("normalize", False):
        return learned_policy(model, None, scale)
    with open(stats, "rb") as fh:
        return learned_policy(model, pickle.load(fh), scale)


def learning_curve(mode: str, out: Path, baselines: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # SB3's Monitor files (a JSON comment line, then r,l,t per finished episode), read without pandas
    episodes = []
    for path in sorted((out / f"monitor_{mode}").glob("*.monitor.csv")):
        with open(path) as fh:
            fh.readline()
            episodes += [(float(row["t"]), float(row["r"]), int(row["l"])) for row in csv.DictReader(fh)]
    episodes.sort()
    if not episodes:
        return
    returns = np.array([r for _, r, _ in episodes])
    steps = np.cumsum([n for _, _, n in episodes])
    window = max(1, len(returns) // 30)
    smooth = np.convolve(returns, np.ones(window) / window, mode="valid")
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(steps, returns, ".", color="C0", alpha=0.25, label="training episodes")
    ax.plot(steps[window - 1:], smooth, color="C1", label=f"moving mean of {window}")
    for k, (name, value) in enumerate(baselines.items()):
        ax.axhline(value, ls="--", lw=1.2, color=f"C{k + 2}", label=f"{name} (held-out mean)")
    ax.set_xlabel("env steps")
    ax.set_ylabel("episode return")
    ax.set_title(f"PPO, {mode} mode ({MODES[mode][0].split('/')[1]}"
                 f"{', ' + MODES[mode][1]['scenario'] if 'scenario' in MODES[mode][1] else ''})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / f"learning_curve_{mode}.png", dpi=120)
    plt.close(fig)


def table(rows: list[dict]) -> str:
    head = ["mode", "policy", "steps trained", "train wall", "return (mean ± SE)", "success", *TABLE_METRICS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        metrics = ["—" if r[k] is None else f"{r[k]:.3g}" for k in TABLE_METRICS]
        lines.append("| " + " | ".join([r["mode"], r["policy"], r["trained"], r["wall"],
                                        f"{r['return_mean']:.1f} ± {r['return_se']:.1f}",
                                        f"{r['success_rate']:.0%}", *metrics]) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--modes", nargs="+", choices=list(MODES), default=list(MODES))
    parser.add_argument("--steps", type=int, default=1_000_000, help="env steps per training (at most 1M)")
    parser.add_argument("--envs", type=int, default=8, help="envs per PPO rollout")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-seeds", type=int, default=len(HELD_OUT_SEEDS), help="held-out episodes (seeds 1000…)")
    parser.add_argument("--out", type=Path, default=Path("rl_runs"))
    parser.add_argument("--log-std-init", type=float, default=None,
                        help="the policy's initial log σ (default per mode: LOG_STD_INIT)")
    parser.add_argument("--normalize", action=argparse.BooleanOptionalAction, default=None,
                        help="VecNormalize the observation and the reward (default per mode: NORMALIZE)")
    parser.add_argument("--action-scale", type=float, default=1.0,
                        help="the policy acts in this fraction of the action range (default 1)")
    parser.add_argument("--gamma", type=float, default=0.99, help="PPO's discount (default 0.99: a 2 s horizon)")
    parser.add_argument("--evaluate-only", action="store_true",
                        help="no training: evaluate the policies ppo_{mode}.zip already in --out (the env may have "
                             "changed since they were trained)")
    args = parser.parse_args(argv)
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        parser.exit(2, "train_rl.py: needs the rl extra: pip install -e \".[rl]\"\n")
    import torch

    torch.set_num_threads(max(1, min(2, os.cpu_count() or 1)))
    args.out.mkdir(parents=True, exist_ok=True)
    seeds = range(1000, 1000 + args.eval_seeds)
    rows = []
    for mode in args.modes:
        env_id, kwargs, others = MODES[mode]
        if args.evaluate_only:
            model, wall = load_policy(mode, args.out), float("nan")
        else:
            print(f"[{mode}] training PPO for {args.steps} steps on {env_id} {kwargs} ...", flush=True)
            log_std = LOG_STD_INIT[mode] if args.log_std_init is None else args.log_std_init
            normalize = NORMALIZE[mode] if args.normalize is None else args.normalize
            model, wall = train(mode, args.steps, args.envs, args.seed, args.out, log_std, normalize,
                                args.action_scale, args.gamma)
        print(f"[{mode}] evaluating on {len(seeds)} held-out seeds", flush=True)
        episodes = {"ppo": evaluate(env_id, model, seeds, **kwargs)}
        for name in others:
            episodes[name] = evaluate(env_id, name, seeds, **kwargs)
        if mode == "residual":  # the classical alternative on the same actuators: PD-SMC as a force policy
            episodes["pd_smc (force)"] = evaluate(env_id, "pd_smc", seeds, scenario=kwargs["scenario"])
        eval_path = args.out / f"eval_{mode}{'_again' if args.evaluate_only else ''}.json"
        with open(eval_path, "w") as fh:
            json.dump(episodes, fh, indent=1, default=float)
        summaries = {name: summarize(eps) for name, eps in episodes.items()}
        if not args.evaluate_only:
            learning_curve(mode, args.out, {name: s["return_mean"] for name, s in summaries.items() if name != "ppo"})
        for name, s in summaries.items():
            trained = "(loaded)" if args.evaluate_only else f"{args.steps:,}"
            rows.append({"mode": mode, "policy": name, "trained": trained if name == "ppo" else "—",
                         "wall": f"{wall / 60:.1f} min" if name == "ppo" and wall == wall else "—", **s})
        print(f"[{mode}] PPO {summaries['ppo']['return_mean']:.1f} ± {summaries['ppo']['return_se']:.1f}, "
              f"{summaries['ppo']['success_rate']:.0%} success (every episode: {eval_path.name})", flush=True)
    text = table(rows)  # printed once, all modes
    (args.out / ("table_again.md" if args.evaluate_only else "table.md")).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
