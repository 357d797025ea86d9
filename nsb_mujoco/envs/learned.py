"""A saved policy as a controller of ``nsb-mujoco bench`` and ``run``: ``policy:PATH``.

``PATH`` is a Stable-Baselines3 model (``PATH`` or ``PATH.zip``) with its card beside it (``PATH.json``,
written by :func:`save_policy`): the algorithm, the env id and keywords it was trained with (task, action
mode, units, dtype) and the sizes of its spaces. A bench unit of ``policy:PATH`` runs its seeds as the rows of
one :class:`~nsb_mujoco.envs.core.EscortCore` on the unit's scenario, made with those keywords: the policy sees
exactly the observation it was trained on (the task's own writer), and the loop sums the bench's metrics and
verdict as it steps (``track_metrics``), with the log a run keeps, so the rows stand beside the classical
controllers' in every table, figure and the leaderboard. The episode is the scenario's (its duration, or
``--duration``); where the task ends an episode early (a robot out of the follow task's arena) the row stops
there and reads as diverged. Stable-Baselines3 (the ``rl`` extra) is imported only here, when such a
controller is asked for.
"""

from __future__ import annotations

import importlib.util
import json
import time
from pathlib import Path

import numpy as np

from ..errors import ScenarioError

PREFIX = "policy:"
CARD_FORMAT = "nsb-mujoco policy 1"
ALGORITHMS = ("PPO", "SAC", "TD3", "A2C", "DDPG")  # Stable-Baselines3's, by class name


def is_policy(name) -> bool:
    """Whether a controller name is a saved policy (``policy:PATH``)."""
    return isinstance(name, str) and name.startswith(PREFIX)


def policy_paths(name: str) -> tuple[Path, Path]:
    """(the model's .zip, its card .json) of ``policy:PATH``."""
    path = Path(name[len(PREFIX):]).expanduser()
    if not str(path) or str(path) == ".":
        raise ScenarioError(f"controller {name!r}: expected policy:PATH, PATH a saved model (.zip)")
    model = path if path.suffix == ".zip" else path.with_name(path.name + ".zip")
    return model, model.with_suffix(".json")


def read_card(name: str) -> dict:
    """The card of ``policy:PATH``, checked: one ScenarioError line naming the file and what is wrong."""
    model, card_path = policy_paths(name)
    if not model.is_file():
        raise ScenarioError(f"controller {name!r}: {model}: no such model file")
    try:
        card = json.loads(card_path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"controller {name!r}: {card_path}: no policy card beside the model (save the policy "
                            "with nsb_mujoco.envs.learned.save_policy, as benchmarks/train_rl.py does)") from None
    except (OSError, ValueError) as err:
        raise ScenarioError(f"controller {name!r}: {card_path}: not a policy card ({err})") from None
    if not isinstance(card, dict) or card.get("format") != CARD_FORMAT:
        raise ScenarioError(f"controller {name!r}: {card_path}: not a policy card of this release "
                            f"(expected format {CARD_FORMAT!r})")
    if card.get("algorithm") not in ALGORITHMS or not isinstance(card.get("env_kwargs"), dict):
        raise ScenarioError(f"controller {name!r}: {card_path}: expected an algorithm of {', '.join(ALGORITHMS)} "
                            "and env_kwargs")
    return card


def require_sb3(name: str) -> None:
    if importlib.util.find_spec("stable_baselines3") is None:
        raise ScenarioError(f"controller {name!r}: a saved policy needs Stable-Baselines3, the rl extra: "
                            'pip install -e ".[rl]" (README, "Reinforcement learning")')


SCENARIO_KEYWORDS = ("scenario", "overrides", "frame_skip", "max_episode_steps", "reset_noise_scale")


def env_keywords(card: dict, duration=None) -> dict:
    """EscortCore's keywords for a unit of the card's policy: the training's, without those that make or change
    its scenario (SCENARIO_KEYWORDS: the unit's scenario runs, its ``--duration`` included)."""
    from .core import registered_keywords

    kw = registered_keywords(card.get("env_id"), card["env_kwargs"])
    for key in SCENARIO_KEYWORDS:
        kw.pop(key, None)
    if duration is not None:
        kw["overrides"] = [f"duration={duration}"]
    return kw


def spaces_card(core) -> dict:
    """What a policy's inputs and outputs mean on ``core``'s episodes: the sizes, the control period, the
    observation's units and bounds (which the scenario's R, starts and duration set) and the action's physical
    range; a run of the policy must give the same."""
    return {"observation_size": int(core.observation_space.shape[0]), "action_size": int(core.action_space.shape[0]),
            "control_period": core.dt, "length_unit": core.observation_units.length,
            "time_unit": core.observation_units.time,
            "observation_low": core.observation_space.low.astype(float).tolist(),
            "observation_high": core.observation_space.high.astype(float).tolist(),
            "action_low": (core.action_offset - core.action_scale).tolist(),
            "action_high": (core.action_offset + core.action_scale).tolist()}


def check_policy(scenario, name: str) -> None:
    """Refuse, before any run, a policy whose card is missing or bad, whose extra is not installed, or whose spaces
    do not fit ``scenario`` (robots, axes, obstacles, control period: the observation's and the action's sizes)."""
    card = read_card(name)
    require_sb3(name)
    fitting_core(scenario, name, card, env_keywords(card))


def fitting_core(scenario, name: str, card: dict, keywords: dict, batch: int = 1, **options):
    """An EscortCore of ``batch`` rows on ``scenario`` with the policy's keywords, refused (one line naming the first
    difference) where its spaces do not mean what they meant in training (spaces_card)."""
    from .core import EscortCore

    core = EscortCore(batch, scenario, **keywords, **options)
    here = spaces_card(core)
    for key, value in here.items():
        trained = card.get(key)
        if trained is not None and np.shape(trained) == np.shape(value) and np.allclose(trained, value, rtol=1e-12,
                                                                                        atol=0.0):
            continue
        if isinstance(value, list) and np.shape(trained) == np.shape(value):
            at = int(np.flatnonzero(~np.isclose(trained, value, rtol=1e-12, atol=0.0))[0])
            difference = f"entry {at} is {trained[at]:g} in training, {value[at]:g} here"
        else:
            difference = f"{_described(trained)} in training, {_described(value)} here"
        raise ScenarioError(f"controller {name!r}: its {key.replace('_', ' ')} differs on {scenario.source}"
                            f"{' with --duration' if keywords.get('overrides') else ''}: {difference} (a policy "
                            "runs on episodes like those it was trained on)")
    return core


def _described(value) -> str:
    return "missing" if value is None else f"{len(value)} values" if isinstance(value, list) else f"{value:g}"


def load_model(name: str, card: dict):
    require_sb3(name)
    import stable_baselines3

    model, _ = policy_paths(name)
    return getattr(stable_baselines3, card["algorithm"]).load(str(model), device="cpu")


def simulate_policy(scenario, name: str, seeds, duration=None, progress=None, observations=None, log_every=None):
    """The runs of ``policy:PATH`` on ``scenario`` for ``seeds`` (one row each, in one batch): a
    sim.Trajectory as ``simulate`` gives (metrics summed as it stepped, the log a run keeps: every ``log_every``-th
    step, by default as sim.simulate decimates it). ``observations``
    (a list) collects the observation of every step, (B, D) each, for a test."""
    from ..sim.trajectory import default_log_every
    from .core import load_env_scenario

    card = read_card(name)
    require_sb3(name)
    seeds = [int(s) for s in seeds]
    kw = env_keywords(card, duration)
    episode = load_env_scenario(scenario, kw.get("overrides", ()))  # its length, for the log's decimation
    log_every = log_every or default_log_every(episode.control_steps, len(seeds), episode.n, episode.dim)
    core = fitting_core(scenario, name, card, kw, len(seeds), track_metrics=True, log_every=log_every)
    model = load_model(name, card)
    start = time.perf_counter()
    obs, _ = core.reset(seeds=seeds)
    done = np.zeros(len(seeds), dtype=bool)
    for step in range(core.max_episode_steps):
        if observations is not None:
            observations.append(obs.copy())
        action = model.predict(obs, deterministic=True)[0]
        obs, _, terminated, truncated, _ = core.step(action)
        done |= terminated | truncated
        if progress is not None:
            progress(step + 1, core.max_episode_steps)
        if done.all():
            break
    return core.loop.trajectory(time.perf_counter() - start, controller=name)


def save_policy(model, path, env_id: str | None, env_kwargs: dict, **about) -> Path:
    """Save ``model`` (a Stable-Baselines3 model) at ``path`` (.zip) with its card (``path.json``): the env id and
    keywords it was trained with and its spaces' sizes, so that ``policy:path`` runs in the bench; ``about``
    (steps trained, seed, ...) goes into the card too. Returns the model's path."""
    from .core import EscortCore, registered_keywords

    model_path, card_path = policy_paths(PREFIX + str(path))
    model.save(str(model_path))
    kw = registered_keywords(env_id, env_kwargs)
    core = EscortCore(1, kw.pop("scenario", "paper_case1_2d"), **kw)
    card = {"format": CARD_FORMAT, "algorithm": type(model).__name__, "env_id": env_id,
            "env_kwargs": dict(env_kwargs), **about, **spaces_card(core)}
    card_path.write_text(json.dumps(card, indent=1) + "\n")
    return model_path
