"""Behaviour cloning of a teacher law into a new SB3 PPO policy, as a starting point for PPO.

:func:`pd_feedforward_actions` is the teacher: a PD law on the spacing error with the
predecessor's acceleration fed forward in full, ``a = a_pred + kp e + kv de/dt``, computed from a
follower's observation (``spacing_error``, ``gap_rate``, the predecessor's received
``rank-1_accel``, or ``leader_accel`` for the first follower) and returned as absolute actions.
Unlike the adaptive law it does not oscillate behind the drive mode's jerk limit
(``train/EXPERIMENTS.md``, "Diagnosis").

:func:`behaviour_clone` rolls the teacher out in a training VecEnv (under ``VecNormalize``, whose
statistics it fits on the way), then fits the policy's mean action to the teacher's actions and
its value function to the discounted (normalised) returns of those rollouts, so that PPO's first
updates start from a working controller and a matching critic (``train/behaviour_clone.py``,
then ``platoon train CONFIG --resume DIR``).
"""

from __future__ import annotations

import numpy as np

from .._validation import ParameterError


def pd_feedforward_actions(
    obs: np.ndarray,
    names: list[str],
    env_cfg,
    kp_per_s2: float = 0.2,
    kv_per_s: float = 0.7,
    kpl_per_s2: float = 0.0,
    kvl_per_s: float = 0.0,
) -> np.ndarray:
    """Absolute actions (slots, 1) of ``a = a_pred + kp e + kv de/dt`` from raw (unnormalised)
    slot observations with entry ``names`` of an env with configuration ``env_cfg``.

    ``kpl``, ``kvl`` (default 0: the predecessor-only law) add ``kpl e_L + kvl de_L/dt`` where
    the follower reads the leader beyond its predecessor (leader slot pinned and a predecessor
    slot of its own, e.g. PLF from the second follower on): ``e_L`` the leader position error
    ``p_0 - p_i - D_i`` and ``de_L/dt`` the leader's speed minus the own, from the leader's data
    as received over V2V extrapolated over its age at the received speed and acceleration."""
    from ..control.cruise import CAR_DRIVE_MODES, TRAIN_DRIVE_MODES

    if env_cfg.action_mode != "absolute":
        raise ParameterError(
            f"the PD feed-forward teacher drives absolute actions; action_mode = {env_cfg.action_mode!r}"
        )
    needed = ("spacing_error", "gap_rate", "rank-1_mask", "rank-1_accel", "leader_accel")
    missing = [n for n in needed if n not in names]
    if missing:
        raise ParameterError(f"the PD feed-forward teacher needs the observation entries {missing} (PF-type topology)")
    o = np.asarray(obs, dtype=float)
    col = {n: names.index(n) for n in needed}
    # the first follower's predecessor is the leader: its slot is the leader's, not rank-1's
    a_pred = np.where(o[:, col["rank-1_mask"]] > 0.5, o[:, col["rank-1_accel"]], o[:, col["leader_accel"]])
    demand = (
        a_pred * env_cfg.accel_scale_mps2
        + kp_per_s2 * o[:, col["spacing_error"]] * env_cfg.position_scale_m
        + kv_per_s * o[:, col["gap_rate"]] * env_cfg.relative_speed_scale_mps
    )
    if kpl_per_s2 or kvl_per_s:
        lead = (o[:, names.index("leader_mask")] > 0.5) & (o[:, col["rank-1_mask"]] > 0.5)
        # the leader's data as received is ``age`` old: extrapolated to now at its received
        # speed and acceleration (the adaptive law does the same), else every lost packet
        # steps the position error by the leader's speed times the period
        age = o[:, names.index("leader_age")] * env_cfg.age_scale_s
        a_lead = o[:, col["leader_accel"]] * env_cfg.accel_scale_mps2
        v_lead = o[:, names.index("speed")] * env_cfg.speed_scale_mps
        v_lead = v_lead + o[:, names.index("leader_relative_speed")] * env_cfg.relative_speed_scale_mps
        e_lead = o[:, names.index("leader_position_error")] * env_cfg.position_scale_m
        e_lead = e_lead + v_lead * age + 0.5 * a_lead * age**2
        dv_lead = o[:, names.index("leader_relative_speed")] * env_cfg.relative_speed_scale_mps + a_lead * age
        demand = demand + np.where(lead, kpl_per_s2 * e_lead + kvl_per_s * dv_lead, 0.0)
    from ..envs.config import CarPlatoonConfig

    modes = CAR_DRIVE_MODES if isinstance(env_cfg, CarPlatoonConfig) else TRAIN_DRIVE_MODES
    mode = modes[env_cfg.drive_mode]
    action = np.where(demand >= 0.0, demand / mode.max_accel_mps2, demand / mode.max_decel_mps2)
    return np.clip(action, -1.0, 1.0).reshape(-1, 1).astype(np.float32)


def behaviour_clone(model, teacher, steps: int, epochs: int = 10, batch_size: int = 1024, seed: int = 0) -> dict:
    """Fit ``model`` (SB3 PPO on a ``VecNormalize``'d VecEnv) to ``teacher(raw_obs) -> actions``.

    Rolls the teacher out for ``steps`` agent steps (``steps / num_envs`` vector steps; the
    VecNormalize statistics update as in training), then ``epochs`` passes of Adam over the
    samples: mean squared error of the policy's mean action against the teacher's, and of the
    value against the discounted normalised return (an episode end counts as terminal). Returns
    the final losses."""
    import torch

    venv = model.get_env()
    vn = model.get_vec_normalize_env()
    gamma = float(model.gamma)
    n = venv.num_envs
    n_steps = max(1, int(steps) // n)

    def original(o):
        return (vn.get_original_obs() if vn is not None else o).copy()

    now = original(venv.reset())
    raw, acts, rews, dones = [], [], [], []
    for _ in range(n_steps):
        a = teacher(now)
        o, r, d, _ = venv.step(a)
        raw.append(now)
        acts.append(a)
        rews.append(r.astype(np.float64))
        dones.append(d.astype(bool))
        now = original(o)  # after an episode end: the restarted episode's first observation
    raw = np.stack(raw)  # (T, n, D): the observation each action was taken on
    acts, rews, dones = np.stack(acts), np.stack(rews), np.stack(dones)
    ret = np.zeros_like(rews)
    running = np.zeros(n)
    for t in range(n_steps - 1, -1, -1):
        running = rews[t] + gamma * running * (~dones[t])
        ret[t] = running
    obs = raw.reshape(n_steps * n, -1)
    if vn is not None:
        obs = vn.normalize_obs(obs)  # with the final statistics, as the fine-tuning starts
    x = torch.as_tensor(obs, dtype=torch.float32)
    y = torch.as_tensor(acts.reshape(-1, acts.shape[-1]), dtype=torch.float32)
    g = torch.as_tensor(ret.reshape(-1, 1), dtype=torch.float32)
    policy = model.policy
    optim = torch.optim.Adam(policy.parameters(), lr=1e-3)
    rng = np.random.default_rng(seed)
    losses = {}
    policy.set_training_mode(True)
    for _ in range(int(epochs)):
        order = rng.permutation(len(x))
        for k in range(0, len(x), batch_size):
            idx = torch.as_tensor(order[k : k + batch_size])
            dist = policy.get_distribution(x[idx])
            mean = dist.distribution.mean
            value = policy.predict_values(x[idx])
            loss_pi = torch.mean((mean - y[idx]) ** 2)
            loss_v = torch.mean((value - g[idx]) ** 2)
            optim.zero_grad()
            (loss_pi + 0.5 * loss_v).backward()
            optim.step()
        losses = {"action_mse": loss_pi.item(), "value_mse": loss_v.item()}
    policy.set_training_mode(False)
    return {**losses, "samples": int(len(x)), "teacher_steps": int(n_steps * n)}


def clone_pd_feedforward(
    cfg: dict,
    out,
    steps: int,
    epochs: int = 10,
    kp_per_s2: float = 0.2,
    kv_per_s: float = 0.7,
    kpl_per_s2: float = 0.0,
    kvl_per_s: float = 0.0,
) -> dict:
    """A new model of the resolved training config ``cfg``, cloned from the PD feed-forward
    teacher on the config's training env, saved as ``out/model.zip`` with
    ``out/vecnormalize.pkl`` and ``out/config.toml`` (``platoon train CONFIG --resume out``
    fine-tunes it). Returns the losses and the wall time (also ``out/clone_log.json``)."""
    import json
    import time
    from pathlib import Path

    import torch

    from . import config as tc
    from .trainer import make_train_env, new_model

    if cfg["algorithm"] != "PPO":
        raise ParameterError(f"behaviour cloning starts PPO policies; algorithm = {cfg['algorithm']!r}")
    torch.set_num_threads(cfg["torch_threads"])
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env_cfg = tc.env_config(cfg)
    model = new_model(cfg, make_train_env(cfg, cfg["seed"]))
    names = model.get_env().get_attr("observation_names", [0])[0]

    def teacher(raw):
        return pd_feedforward_actions(raw, names, env_cfg, kp_per_s2, kv_per_s, kpl_per_s2, kvl_per_s)

    log = behaviour_clone(model, teacher, steps, epochs=epochs, seed=cfg["seed"])
    model.save(out / "model.zip")
    vn = model.get_vec_normalize_env()
    if vn is not None:
        vn.save(str(out / "vecnormalize.pkl"))
    tc.write(cfg, out / "config.toml")
    log.update(
        kp_per_s2=kp_per_s2,
        kv_per_s=kv_per_s,
        kpl_per_s2=kpl_per_s2,
        kvl_per_s=kvl_per_s,
        epochs=int(epochs),
        wall_s=time.perf_counter() - t0,
    )
    (out / "clone_log.json").write_text(json.dumps(log, indent=1))
    model.get_env().close()
    return log


def bc_regularized_ppo_class():
    """SB3 PPO whose loss has one more term, ``coef * mean((mean action - teacher action)^2)``
    over each minibatch (the teacher's actions from the minibatch's observations, un-normalised
    with the current VecNormalize statistics), so that the fine-tuning stays near the cloned law
    where the PPO objective does not pay to leave it. Set :attr:`bc_teacher` (raw observations
    -> actions) and :attr:`bc_coef` after building or loading the model; ``bc_coef = 0`` is PPO.
    The update is SB3 2.x's ``PPO.train`` with that term added (and logged as ``train/bc_loss``)."""
    import torch as th
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import explained_variance
    from torch.nn import functional as F

    class BCRegularizedPPO(PPO):
        bc_coef: float = 0.0
        bc_teacher = None

        def _excluded_save_params(self) -> list[str]:
            return [*super()._excluded_save_params(), "bc_teacher"]

        def _teacher_targets(self, obs: th.Tensor) -> th.Tensor:
            o = obs.detach().cpu().numpy()
            vn = self.get_vec_normalize_env()
            if vn is not None:
                o = vn.unnormalize_obs(o)
            return th.as_tensor(np.asarray(self.bc_teacher(o), dtype=np.float32), device=obs.device)

        def train(self) -> None:  # SB3 2.x PPO.train with the behaviour-cloning term
            if not self.bc_coef or self.bc_teacher is None:
                return super().train()
            self.policy.set_training_mode(True)
            self._update_learning_rate(self.policy.optimizer)
            clip_range = self.clip_range(self._current_progress_remaining)
            if self.clip_range_vf is not None:
                clip_range_vf = self.clip_range_vf(self._current_progress_remaining)
            entropy_losses, pg_losses, value_losses, bc_losses, clip_fractions = [], [], [], [], []
            continue_training = True
            for _epoch in range(self.n_epochs):
                approx_kl_divs = []
                for rollout_data in self.rollout_buffer.get(self.batch_size):
                    actions = rollout_data.actions
                    values, log_prob, entropy = self.policy.evaluate_actions(rollout_data.observations, actions)
                    values = values.flatten()
                    advantages = rollout_data.advantages
                    if self.normalize_advantage and len(advantages) > 1:
                        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                    ratio = th.exp(log_prob - rollout_data.old_log_prob)
                    policy_loss_1 = advantages * ratio
                    policy_loss_2 = advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)
                    policy_loss = -th.min(policy_loss_1, policy_loss_2).mean()
                    pg_losses.append(policy_loss.item())
                    clip_fractions.append(th.mean((th.abs(ratio - 1) > clip_range).float()).item())
                    if self.clip_range_vf is None:
                        values_pred = values
                    else:
                        values_pred = rollout_data.old_values + th.clamp(
                            values - rollout_data.old_values, -clip_range_vf, clip_range_vf
                        )
                    value_loss = F.mse_loss(rollout_data.returns, values_pred)
                    value_losses.append(value_loss.item())
                    entropy_loss = -th.mean(-log_prob) if entropy is None else -th.mean(entropy)
                    entropy_losses.append(entropy_loss.item())
                    mean = self.policy.get_distribution(rollout_data.observations).distribution.mean
                    bc_loss = th.mean((mean - self._teacher_targets(rollout_data.observations)) ** 2)
                    bc_losses.append(bc_loss.item())
                    loss = (
                        policy_loss
                        + self.ent_coef * entropy_loss
                        + self.vf_coef * value_loss
                        + float(self.bc_coef) * bc_loss
                    )
                    with th.no_grad():
                        log_ratio = log_prob - rollout_data.old_log_prob
                        approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                        approx_kl_divs.append(approx_kl_div)
                    if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                        continue_training = False
                        break
                    self.policy.optimizer.zero_grad()
                    loss.backward()
                    th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                    self.policy.optimizer.step()
                self._n_updates += 1
                if not continue_training:
                    break
            explained_var = explained_variance(
                self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten()
            )
            self.logger.record("train/entropy_loss", np.mean(entropy_losses))
            self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
            self.logger.record("train/value_loss", np.mean(value_losses))
            self.logger.record("train/bc_loss", np.mean(bc_losses))
            self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
            self.logger.record("train/clip_fraction", np.mean(clip_fractions))
            self.logger.record("train/loss", loss.item())
            self.logger.record("train/explained_variance", explained_var)
            if hasattr(self.policy, "log_std"):
                self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
            self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
            self.logger.record("train/clip_range", clip_range)

    return BCRegularizedPPO


__all__ = ["bc_regularized_ppo_class", "behaviour_clone", "clone_pd_feedforward", "pd_feedforward_actions"]
