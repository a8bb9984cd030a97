"""Train a hover policy with stable-baselines3 PPO on ``quavmj/Hover-v0`` with the attitude action type.

    nice -n 5 python experiments/train_hover.py --cpu-minutes 20 --minutes 75 --episode-s 4 \
        --reward '{"alive": 5, "distance": 4}' --eval-every 250000      # pip install -e '.[rl,rl-train]'

The budget is wall clock (``--minutes``) and CPU time (``--cpu-minutes``: this process's, torch on
one thread, evaluations not charged), whichever ends first: on a shared machine a wall minute buys a
fraction of a core. ``--episode-s``, ``--reward`` (JSON over :data:`ENV_KWARGS`' weights) and
``--ppo`` (JSON over :data:`PPO_KWARGS`) set what is trained; the evaluation always flies 3 s episodes.

One policy is shared by the four agents (parameter sharing): each agent's row of the observation is
one sample, so an environment step gives four (:class:`AgentsVecEnv`). The policy commands roll,
pitch, yaw rate and collective thrust (``action_type="attitude"``, tracked by the compiled inner
loop at the physics rate), 50 times a second; ``reset(seed=s)`` draws the initial errors and the
disturbance phases (the registered environment's default), so every episode differs.

Written (``--out``, default ``docs/environments/``): ``train_hover.png`` (the learning curve: mean
episode return per agent and the evaluated hover error against the samples trained on) and
``train_hover.json`` (the curve, the final evaluation, the budgets, the wall and CPU time used, the
settings and the machine's load), both atomically; ``experiments/train_hover_report.py`` writes the
docs paragraph from the json. The hover error is the mean over agents and evaluation episodes of ‖p − p_ref‖ over
t ∈ [2, 3] s of a deterministic policy's episodes (seeds 10 000 + j, never trained on); an episode
that terminates before 3 s counts as failed.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path

import gymnasium
import numpy as np

try:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecEnv, VecNormalize
except ImportError as err:  # pragma: no cover - exercised without the extra
    raise SystemExit(f"train_hover needs the rl-train extra: pip install -e '.[rl,rl-train]' ({err})") from None

import quavmj.envs  # noqa: F401  (registers quavmj/Hover-v0)
from quavmj.outputs.rundir.files import write_atomic, write_png_atomic

#: The environment trained on: Hover-v0 (its disturbances, its reset draws), attitude actions at 50 Hz,
#: 3 s episodes; the reward keeps the documented terms with an alive bonus (without one, ending an
#: episode early is cheaper than flying it: here a step is worth flying up to 0.45 m off) and a larger
#: tracking weight.
ENV_KWARGS = {"action_type": "attitude", "control_period": 0.02, "overrides": {"duration": 3.0},
              "reward_weights": {"tracking": 5.0, "velocity": 0.5, "margin": 10.0, "effort": 0.01, "alive": 1.0,
                                 "termination": 10.0}}
SETTLE = 2.0  # s: the hover error is measured after this
EVAL_SEED = 10_000


class AgentsVecEnv(VecEnv):
    """``copies`` Hover environments' agents as one SB3 VecEnv of ``copies × N`` samples (parameter sharing).

    Each agent is rewarded by its own term; an episode ends for all the agents of its copy at once
    (``terminal_observation`` and ``TimeLimit.truncated`` in each agent's info, as SB3 expects).
    """

    def __init__(self, copies: int, seed: int, env_kwargs: dict) -> None:
        self.envs = [gymnasium.make("quavmj/Hover-v0", **env_kwargs).unwrapped for _ in range(copies)]
        e = self.envs[0]
        self.n = e.episode.n
        high = e.observation_space.high[0].astype(np.float32)  # float32 for torch, cast here (no precision warning)
        obs_space = gymnasium.spaces.Box(-high, high, dtype=np.float32)
        act_space = gymnasium.spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        super().__init__(copies * self.n, obs_space, act_space)
        self._seed = seed
        self._episodes = 0
        self._actions = None
        self.returns: list[tuple[float, float, float]] = []  # (t_wall, mean return per agent, length [s])
        self._ret = np.zeros(copies * self.n)
        self._t0 = time.time()

    def _next_seed(self) -> int:
        self._episodes += 1
        return self._seed * 1_000_003 + self._episodes

    def reset(self):
        obs = [env.reset(seed=self._next_seed())[0] for env in self.envs]
        self._ret[:] = 0.0
        return np.concatenate(obs).astype(np.float32)

    def step_async(self, actions) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(len(self.envs), self.n, 4)

    def step_wait(self):
        obs, rew, dones, infos = [], [], [], []
        for c, env in enumerate(self.envs):
            out = env.episode.step(self._actions[c])
            o, r = out.obs, out.rewards
            done = out.terminated or out.truncated
            sl = slice(c * self.n, (c + 1) * self.n)
            self._ret[sl] += r
            info = [{} for _ in range(self.n)]
            if done:
                self.returns.append((time.time() - self._t0, float(self._ret[sl].mean()), out.info["t"]))
                self._ret[sl] = 0.0
                for i in range(self.n):
                    info[i] = {"terminal_observation": o[i].astype(np.float32),
                               "TimeLimit.truncated": bool(out.truncated and not out.terminated)}
                o, _ = env.reset(seed=self._next_seed())
            obs.append(o)
            rew.append(r)
            dones += [done] * self.n
            infos += info
        return (np.concatenate(obs).astype(np.float32), np.concatenate(rew).astype(np.float32), np.array(dones),
                infos)

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name, None)] * self.num_envs

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [None] * self.num_envs

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * self.num_envs


def evaluate(policy, norm: VecNormalize | None, episodes: int, env_kwargs: dict) -> dict:
    """The hover error of ``policy`` (deterministic) over ``episodes`` unseen seeds (module docstring)."""
    env = gymnasium.make("quavmj/Hover-v0", **env_kwargs).unwrapped
    errors, survived, lengths = [], 0, []
    for j in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + j)
        late, terminated = [], False
        while True:
            x = obs.astype(np.float32)
            if norm is not None:
                x = norm.normalize_obs(x)
            action, _ = policy.predict(x, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            if info["t"] >= SETTLE - 1e-9:
                late.append(np.linalg.norm(info["pos_err"], axis=1).mean())
            if terminated or truncated:
                break
        lengths.append(info["t"])
        if not terminated:
            survived += 1
            errors.append(float(np.mean(late)))
    return {"episodes": episodes, "survived": survived, "mean_length_s": float(np.mean(lengths)),
            "hover_error_m": float(np.mean(errors)) if errors else None,
            "hover_error_max_m": float(np.max(errors)) if errors else None}


def mean_return(act, episodes: int, env_kwargs: dict) -> dict:
    """The mean episode return per agent and length of the policy ``act(obs) -> action`` over the
    evaluation seeds."""
    env = gymnasium.make("quavmj/Hover-v0", **env_kwargs).unwrapped
    returns, lengths = [], []
    for j in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + j)
        total = 0.0
        while True:
            out = env.episode.step(act(obs))
            obs = out.obs
            total += float(out.rewards.mean())
            if out.terminated or out.truncated:
                break
        returns.append(total)
        lengths.append(out.info["t"])
    return {"mean_return": float(np.mean(returns)), "mean_length_s": float(np.mean(lengths))}


def random_baseline(episodes: int, env_kwargs: dict) -> dict:
    """:func:`mean_return` of uniformly random actions (the slow test's reference)."""
    rng = np.random.default_rng(0)
    return mean_return(lambda obs: rng.uniform(-1, 1, (obs.shape[0], 4)), episodes, env_kwargs)


def policy_act(model, norm: VecNormalize | None):
    """The trained policy as ``act(obs) -> action`` (deterministic, on normalised observations)."""
    def act(obs):
        x = obs.astype(np.float32)
        return model.predict(norm.normalize_obs(x) if norm is not None else x, deterministic=True)[0]
    return act


def cpu_seconds() -> float:
    """This process's CPU time, user + system, every thread (torch runs one: one core = one CPU-second a second)."""
    return time.process_time()


class Budget(BaseCallback):
    """Stops at the wall-clock or the CPU-time budget, whichever comes first; evaluates every ``every``
    samples (the curve's error points). The evaluations' own CPU time is not charged to the budget
    (they measure the policy, they do not train it) and is recorded apart."""

    def __init__(self, seconds: float, every: int, eval_episodes: int, env_kwargs: dict,
                 cpu_seconds_budget: float = float("inf")) -> None:
        super().__init__()
        self.seconds, self.every, self.eval_episodes, self.env_kwargs = seconds, every, eval_episodes, env_kwargs
        self.cpu_budget = cpu_seconds_budget
        self.t0, self.cpu0 = time.time(), cpu_seconds()
        self.eval_cpu = 0.0
        self.next_eval = every
        self.evals: list[dict] = []

    def train_cpu(self) -> float:
        """CPU seconds spent training (stepping the environments and updating the policy) so far."""
        return cpu_seconds() - self.cpu0 - self.eval_cpu

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_eval:
            self.next_eval += self.every
            c0 = cpu_seconds()
            norm = self.model.get_vec_normalize_env()
            result = evaluate(self.model, norm, self.eval_episodes, self.env_kwargs)
            self.eval_cpu += cpu_seconds() - c0
            result.update(samples=int(self.num_timesteps), wall_s=time.time() - self.t0, cpu_s=self.train_cpu())
            self.evals.append(result)
            print(f"[{result['wall_s']:6.0f} s, {result['cpu_s']:6.0f} CPU-s] {self.num_timesteps:8d} samples: hover "
                  f"error {result['hover_error_m']} m, {result['survived']}/{result['episodes']} survived", flush=True)
        return time.time() - self.t0 < self.seconds and self.train_cpu() < self.cpu_budget


#: PPO's settings (``train``'s defaults; the json records the ones a run used).
PPO_KWARGS = {"n_steps": 256, "batch_size": 512, "n_epochs": 10, "learning_rate": 3e-4, "gamma": 0.99,
              "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
              "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -0.5}}


def train(minutes: float, seed: int = 0, copies: int = 2, eval_every: int = 100_000, eval_episodes: int = 5,
          env_kwargs: dict | None = None, verbose: int = 0, samples: int = 10**9, cpu_minutes: float = float("inf"),
          ppo_kwargs: dict | None = None):
    """PPO on the agents of ``copies`` environments for ``minutes`` of wall clock, ``cpu_minutes`` of
    training CPU time or ``samples``, whichever comes first; returns ``(model, vec_normalize, vec_env,
    budget callback)``."""
    import torch

    torch.set_num_threads(1)  # one core: a CPU-minute is a wall-minute of an idle core
    kwargs = dict(ENV_KWARGS if env_kwargs is None else env_kwargs)
    ppo = {**PPO_KWARGS, **(ppo_kwargs or {})}
    venv = AgentsVecEnv(copies, seed, kwargs)
    norm = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=ppo["gamma"])
    model = PPO("MlpPolicy", norm, seed=seed, verbose=verbose, device="cpu", **ppo)
    budget = Budget(minutes * 60.0, eval_every, eval_episodes, eval_kwargs(kwargs), cpu_minutes * 60.0)
    model.learn(total_timesteps=samples, callback=budget)
    return model, norm, venv, budget


def _figure(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    curve = np.array(result["returns"]) if result["returns"] else np.zeros((0, 4))
    if len(curve):
        k = max(1, len(curve) // 50)
        smooth = np.convolve(curve[:, 1], np.ones(k) / k, mode="valid")
        a.plot(curve[k - 1:, 3] / 1e3, smooth, label="PPO (mean over episodes)")
    a.axhline(result["random"]["mean_return"], color="grey", ls="--", label="random actions")
    a.set_xlabel("samples trained on [thousands]")
    a.set_ylabel("episode return per agent")
    a.legend(fontsize=8)
    ev = [e for e in result["evals"] if e["hover_error_m"] is not None]
    if ev:
        b.plot([e["samples"] / 1e3 for e in ev], [100 * e["hover_error_m"] for e in ev], "o-")
    b.axhline(100 * result["target_m"], color="grey", ls="--", label=f"target {100 * result['target_m']:g} cm")
    b.set_xlabel("samples trained on [thousands]")
    b.set_ylabel("hover error after 2 s [cm]")
    b.set_yscale("log")
    b.legend(fontsize=8)
    fig.suptitle(f"PPO on quavmj/Hover-v0, attitude actions: {result['train_cpu_s'] / 60:.1f} CPU-min of training "
                 f"in {result['minutes_used']:.1f} min wall clock, load average {result['load_before'][0]:.1f} on "
                 f"{result['cpus']} cores", fontsize=10)
    fig.tight_layout()
    write_png_atomic(fig, path)
    plt.close(fig)


def eval_kwargs(env_kwargs: dict) -> dict:
    """The evaluation's environment: the training one with 3 s episodes (the error is read over [2, 3] s)."""
    return {**env_kwargs, "overrides": {**env_kwargs.get("overrides", {}), "duration": 3.0}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=20.0, help="wall-clock training budget (default 20)")
    ap.add_argument("--cpu-minutes", type=float, default=None,
                    help="CPU-time training budget (process CPU time, torch on one thread; default none)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--copies", type=int, default=2, help="environments (each gives 4 agents' samples)")
    ap.add_argument("--episode-s", type=float, default=None, help="training episode length [s] (default 3)")
    ap.add_argument("--reward", default=None, help="reward weights as JSON, over the default's")
    ap.add_argument("--ppo", default=None, help="PPO settings as JSON, over PPO_KWARGS")
    ap.add_argument("--eval-every", type=int, default=100_000, help="samples between evaluations")
    ap.add_argument("--eval-episodes", type=int, default=5, help="episodes of each evaluation during training")
    ap.add_argument("--final-episodes", type=int, default=10, help="episodes of the final evaluation")
    ap.add_argument("--target", type=float, default=0.05, help="the stated hover error [m] (default 0.05)")
    ap.add_argument("--out", default="docs/environments", help="where the figure and the JSON go")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = json.loads(json.dumps(ENV_KWARGS))
    if args.episode_s is not None:
        env_kwargs["overrides"]["duration"] = args.episode_s
    if args.reward:
        env_kwargs["reward_weights"].update(json.loads(args.reward))
    ppo = {**PPO_KWARGS, **(json.loads(args.ppo) if args.ppo else {})}
    ev_kwargs = eval_kwargs(env_kwargs)
    load = os.getloadavg()
    t0, cpu0 = time.time(), cpu_seconds()
    cpu_minutes = float("inf") if args.cpu_minutes is None else args.cpu_minutes
    model, norm, venv, budget = train(args.minutes, args.seed, args.copies, args.eval_every, args.eval_episodes,
                                      env_kwargs, cpu_minutes=cpu_minutes, ppo_kwargs=ppo)
    minutes_used = (time.time() - t0) / 60.0
    cpu_s = cpu_seconds() - cpu0  # this process's CPU time (torch on one thread), evaluations included
    train_cpu_s = budget.train_cpu()
    final = evaluate(model, norm, args.final_episodes, ev_kwargs)
    final.update(samples=int(model.num_timesteps), wall_s=time.time() - t0, cpu_s=train_cpu_s)
    budget.evals.append(final)
    returns = []
    total = 0.0
    for wall, ret, length in venv.returns:  # samples at each episode's end, from its length
        total += length / env_kwargs["control_period"] * venv.n
        returns.append((wall, ret, length, total))
    reached = next((e for e in budget.evals if e["hover_error_m"] is not None and e["survived"] == e["episodes"]
                    and e["hover_error_m"] <= args.target), None)
    result = {
        "command": shlex.join(["nice", "-n", "5", "python", "experiments/train_hover.py",
                               *(sys.argv[1:] if argv is None else argv)]),
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()), "cpus": os.cpu_count(),
        "load_before": load, "load_after": os.getloadavg(), "minutes_budget": args.minutes,
        "cpu_minutes_budget": args.cpu_minutes, "minutes_used": minutes_used, "cpu_s": cpu_s,
        "train_cpu_s": train_cpu_s, "eval_cpu_s": budget.eval_cpu, "cpu_share": cpu_s / (minutes_used * 60.0),
        "samples": int(model.num_timesteps), "env_kwargs": env_kwargs, "eval_env_kwargs": ev_kwargs,
        "ppo": ppo, "copies": args.copies, "settle_s": SETTLE,
        "target_m": args.target, "final": final, "evals": budget.evals,
        "reached_target": reached, "random": random_baseline(args.final_episodes, ev_kwargs),
        "returns": returns,
    }
    write_atomic(out / "train_hover.json", json.dumps(result, indent=1))
    _figure(result, out / "train_hover.png")
    state = "reached" if reached else "did not reach"
    print(f"{state} the target {args.target} m: final hover error {final['hover_error_m']} m "
          f"({final['survived']}/{final['episodes']} episodes survived) after {model.num_timesteps} samples, "
          f"{minutes_used:.1f} min wall, {train_cpu_s / 60:.1f} CPU-min training ({cpu_s / 60:.1f} in all); "
          f"load average {load[0]:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
