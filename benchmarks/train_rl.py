"""A learned baseline: PPO (Stable-Baselines3) on the v1 escort envs, evaluated on held-out seeds beside the
zero, random and classical policies (the optional extra ``rl``: ``pip install -e ".[rl]"``).

Run:  python benchmarks/train_rl.py [--modes velocity force residual follow follow_residual] [--steps 1000000]
                                    [--envs 8] [--seed 0] [--train-seeds 0 1 2] [--out rl_runs] [--eval-seeds 20]
                                    [--evaluate-only] [--log-std-init X] [--normalize] [--action-scale S] [--gamma G]
      python benchmarks/train_rl.py --throughput 100000 [--envs 8]

The learnable tasks (``follow``, ``follow_residual``: the follow task, ``nsb_mujoco/EscortFollow2D-v0``, made for a
learner in force mode) train SB3's PPO with all of its defaults over the project's batched vector env
(``nsb_mujoco.envs.sb3.EscortSB3VecEnv``, ``--envs`` episodes in one closed loop), once per ``--train-seeds``:

- ``follow``: the policy is the inner layer in force mode (±20 N); compared on the same held-out episodes with
  IRPD-SMC and PD-SMC (each the env's inner controller under a zero residual: exactly the classical run), the
  zero and the random policy;
- ``follow_residual``: the policy adds up to ±50 N (``residual_scale`` 5) to IRPD-SMC's force on
  ``saturated_2d_v1`` (±10 N actuators, where IRPD-SMC as printed winds up and leaves the arena); compared with
  IRPD-SMC alone and with ``irpd_smc_aw`` (its anti-windup option).

Each trained policy is saved with its card (``ppo_{mode}_seed{s}.zip`` and ``.json``: ``nsb-mujoco bench
--controllers policy:rl_runs/ppo_follow_seed0``), its training episodes in ``monitor_{mode}_seed{s}/``, and
``learning_curve_{mode}.png`` shows every seed's. ``--throughput N`` trains PPO for N steps twice, over the
project's vector env and over SB3's ``DummyVecEnv`` of ``--envs`` single envs of the same id, and prints both
rates. The options below change PPO's training for the older modes only.

The last four change PPO's training (SB3's defaults otherwise): the initial exploration, VecNormalize of the
observation and reward, a policy acting in a fraction S of the action range, the discount. They are saved
with the policy (``policy_{mode}.json``, ``vecnormalize_{mode}.pkl``), so ``--evaluate-only`` evaluates it as
trained.

Per older mode, one training of ``--steps`` env steps (PPO with n_steps 1024, batch 256, SB3's make_vec_env):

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

FOLLOW_ID = "nsb_mujoco/EscortFollow2D-v0"
RESIDUAL = {"scenario": "saturated_2d_v1", "action_mode": "residual", "inner_controller": "irpd_smc",
            "residual_scale": 5.0}
FOLLOW = {
    # mode: (env keywords, the policies it is compared with: label -> (policy, env keywords over the mode's))
    "follow": ({"action_mode": "force"},
               {"irpd_smc": ("zero", {"action_mode": "residual", "inner_controller": "irpd_smc"}),
                "pd_smc": ("zero", {"action_mode": "residual", "inner_controller": "pd_smc"}),
                "zero": ("zero", {}), "random": ("random", {})}),
    "follow_residual": (RESIDUAL,
                        {"irpd_smc": ("zero", {}),
                         "irpd_smc_aw": ("zero", {"overrides": ["controller.anti_windup=conditional"]}),
                         "random": ("random", {})}),
}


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


def monitor_episodes(folder: Path) -> list[tuple[float, float, int]]:
    """(time, return, length) of each episode of SB3's Monitor/VecMonitor files in ``folder`` (a JSON comment line,
    then r,l,t per finished episode), read without pandas, in the order they ended."""
    episodes = []
    for path in sorted(folder.glob("*.monitor.csv")):
        with open(path) as fh:
            fh.readline()
            episodes += [(float(row["t"]), float(row["r"]), int(row["l"])) for row in csv.DictReader(fh)]
    return sorted(episodes)


def learning_curve(mode: str, out: Path, baselines: dict, runs: dict | None = None, title: str | None = None) -> None:
    """learning_curve_{mode}.png: the training episodes' returns against env steps, a moving mean per run (``runs``:
    label -> its monitor folder; default the mode's one), and the baselines' held-out means."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = runs or {"training episodes": out / f"monitor_{mode}"}
    fig, ax = plt.subplots(figsize=(7, 4))
    drawn = False
    for k, (label, folder) in enumerate(runs.items()):
        episodes = monitor_episodes(folder)
        if not episodes:
            continue
        drawn = True
        returns = np.array([r for _, r, _ in episodes])
        steps = np.cumsum([n for _, _, n in episodes])
        window = max(1, len(returns) // 30)
        smooth = np.convolve(returns, np.ones(window) / window, mode="valid")
        ax.plot(steps, returns, ".", color=f"C{k}", alpha=0.15 if len(runs) > 1 else 0.25, markersize=2)
        ax.plot(steps[window - 1:], smooth, color=f"C{k}", label=f"{label} (moving mean of {window})")
    if not drawn:
        plt.close(fig)
        return
    for k, (name, value) in enumerate(baselines.items()):
        ax.axhline(value, ls="--", lw=1.2, color=f"C{k + len(runs)}", label=f"{name} (held-out mean)")
    ax.set_xlabel("env steps")
    ax.set_ylabel("episode return")
    ax.set_title(title or f"PPO, {mode} mode ({MODES[mode][0].split('/')[1]}"
                 f"{', ' + MODES[mode][1]['scenario'] if 'scenario' in MODES[mode][1] else ''})")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / f"learning_curve_{mode}.png", dpi=120)
    plt.close(fig)


def train_follow(mode: str, steps: int, envs: int, seed: int, out: Path):
    """One PPO training on the follow task with SB3's defaults over the project's vector env (``envs`` episodes in
    one closed loop), saved with its card; returns (model, wall seconds)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from nsb_mujoco.envs.learned import save_policy
    from nsb_mujoco.envs.sb3 import EscortSB3VecEnv

    kwargs = FOLLOW[mode][0]
    tag = f"{mode}_seed{seed}"
    (out / f"monitor_{tag}").mkdir(parents=True, exist_ok=True)
    for old in (out / f"monitor_{tag}").glob("*.monitor.csv"):
        old.unlink()
    venv = VecMonitor(EscortSB3VecEnv(envs, FOLLOW_ID, **kwargs), filename=str(out / f"monitor_{tag}" / "vec"))
    model = PPO("MlpPolicy", venv, seed=seed, verbose=0, device="cpu")  # SB3's defaults, every one
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - start
    save_policy(model, out / f"ppo_{tag}", FOLLOW_ID, kwargs, trained_steps=steps, training_seed=seed,
                envs=envs, wall_s=round(wall, 1))
    venv.close()
    return model, wall


def run_follow(mode: str, args, seeds) -> list[dict]:
    """Train (or load) one policy per --train-seeds on a follow mode, evaluate each and the mode's comparisons on
    the held-out seeds; the table's rows."""
    from stable_baselines3 import PPO

    from nsb_mujoco.envs.learned import read_card

    kwargs, others = FOLLOW[mode]
    episodes, walls = {}, {}
    for seed in args.train_seeds:
        tag = f"{mode}_seed{seed}"
        if args.evaluate_only:  # as trained: the keywords of its card
            model, walls[seed] = PPO.load(args.out / f"ppo_{tag}", device="cpu"), float("nan")
            kwargs = read_card(f"policy:{args.out / f'ppo_{tag}'}")["env_kwargs"]
        else:
            print(f"[{mode}] training PPO (SB3's defaults) for {args.steps} steps, seed {seed}, on {FOLLOW_ID} "
                  f"{kwargs} ...", flush=True)
            model, walls[seed] = train_follow(mode, args.steps, args.envs, seed, args.out)
        episodes[f"ppo (seed {seed})"] = evaluate(FOLLOW_ID, model, seeds, **kwargs)
    for label, (policy, extra) in others.items():
        episodes[label] = evaluate(FOLLOW_ID, policy, seeds, **{**kwargs, **extra})
    eval_path = args.out / f"eval_{mode}{'_again' if args.evaluate_only else ''}.json"
    with open(eval_path, "w") as fh:
        json.dump(episodes, fh, indent=1, default=float)
    summaries = {name: summarize(eps) for name, eps in episodes.items()}
    if not args.evaluate_only:
        learning_curve(mode, args.out, {n: s["return_mean"] for n, s in summaries.items() if not n.startswith("ppo")},
                       {f"seed {s}": args.out / f"monitor_{mode}_seed{s}" for s in args.train_seeds},
                       title=f"PPO (SB3's defaults), {mode} on {FOLLOW_ID.split('/')[1]}")
    rows = []
    for name, s in summaries.items():
        seed = int(name.split()[-1][:-1]) if name.startswith("ppo") else None
        wall = walls.get(seed, float("nan"))
        rows.append({"mode": mode, "policy": name, "trained": "—" if seed is None else
                     ("(loaded)" if args.evaluate_only else f"{args.steps:,}"),
                     "wall": f"{wall / 60:.1f} min" if wall == wall else "—", **s})
        print(f"[{mode}] {name}: {s['return_mean']:.1f} ± {s['return_se']:.1f}, {s['success_rate']:.0%} success",
              flush=True)
    return rows


def throughput(steps: int, envs: int) -> str:
    """PPO (SB3's defaults) for ``steps`` env steps on the follow task, over the project's vector env and over
    DummyVecEnv of ``envs`` single envs, alternated twice: env steps per second of each (training included)."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from nsb_mujoco.envs.sb3 import EscortSB3VecEnv

    makers = {"EscortSB3VecEnv (one closed loop)": lambda: EscortSB3VecEnv(envs, FOLLOW_ID),
              "DummyVecEnv of single envs": lambda: DummyVecEnv([lambda: gym.make(FOLLOW_ID)] * envs)}
    rates = {name: [] for name in makers}
    for _ in range(2):
        for name, make in makers.items():
            venv = make()
            model = PPO("MlpPolicy", venv, seed=0, verbose=0, device="cpu")
            start = time.perf_counter()
            model.learn(total_timesteps=steps)
            rates[name].append(steps / (time.perf_counter() - start))
            venv.close()
    lines = [f"| vector env ({envs} envs, PPO {steps:,} steps) | env steps/s (two runs) |", "|---|---|"]
    lines += [f"| {name} | {', '.join(f'{r:,.0f}' for r in values)} |" for name, values in rates.items()]
    return "\n".join(lines)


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
    parser.add_argument("--modes", nargs="+", choices=[*MODES, *FOLLOW], default=list(MODES))
    parser.add_argument("--train-seeds", nargs="+", type=int, default=[0, 1, 2],
                        help="the follow modes' training seeds (one policy each)")
    parser.add_argument("--task-keyword", action="append", default=[], metavar="KEY=VALUE",
                        help="a follow task keyword for the follow modes' training and evaluation, e.g. "
                             "integral_limit=0 (no error integral in the observation: the ablation)")
    parser.add_argument("--threads", type=int, default=max(1, min(2, os.cpu_count() or 1)),
                        help="PyTorch's threads (default: up to 2; give 1 to each of two trainings run at once: two of "
                             "2 threads on 2 cores ran 10x slower, BENCHMARKS.md)")
    parser.add_argument("--throughput", type=int, default=None, metavar="STEPS",
                        help="measure PPO's env steps/s over the vector env and over DummyVecEnv, then stop")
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
    from nsb_mujoco.core.tasks.follow import FollowTask

    for text in args.task_keyword:
        key, sep, value = text.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = None
        if not sep or number is None or key.strip() not in FollowTask.keywords:
            parser.exit(2, f"train_rl.py: --task-keyword: expected KEY=NUMBER with KEY one of "
                           f"{', '.join(FollowTask.keywords)}, got {text!r}\n")
        for mode in FOLLOW:
            FOLLOW[mode][0][key.strip()] = number
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        parser.exit(2, "train_rl.py: needs the rl extra: pip install -e \".[rl]\"\n")
    import torch

    if args.threads < 1:
        parser.exit(2, f"train_rl.py: --threads: expected a positive number, got {args.threads}\n")
    torch.set_num_threads(args.threads)
    if args.throughput is not None:
        print(throughput(args.throughput, args.envs))
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    seeds = range(1000, 1000 + args.eval_seeds)
    rows = []
    for mode in args.modes:
        if mode in FOLLOW:
            rows += run_follow(mode, args, seeds)
            continue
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
