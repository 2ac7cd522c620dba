"""Object dynamics for CAI: the kinematic prior, the learned models, and their online training.

Conventions (shared with the environment's "state" observation group):
    state s_h (..., 12): robot pose (x, y, yaw), object pose (x, y, yaw), robot velocity (vx, vy, wz),
        object velocity (vx, vy, wz); everything in the world frame.
    action a_h (..., 3): an achievable robot velocity (vx, vy, wz) in the world frame (in training data,
        the velocity achieved after the step).
    next_xy (..., 2): the object's position after one HL step of dt seconds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import torch
import torch.nn.functional as F
from rsl_rl.modules import MLP, EmpiricalNormalization
from torch import Tensor, nn

from caiman.sim.layout import STATE
from caiman.spec import DynamicsTrainSpec

Kind = Literal["kinematic", "learned", "residual"]
KINDS: tuple[str, ...] = ("kinematic", "learned", "residual")

STATE_DIM = 12
ACTION_DIM = 3
OBJECT_DIM = 2

# Features are in SI units of order one; a floor of 0.1 on the running std keeps features that barely
# varied so far (e.g. the object's velocity before the first push) from being blown up later.
_NORM_EPS = 0.1


def kinematic_prior(state: Tensor, action: Tensor, dt: float, eps_p: float) -> Tensor:
    """The paper's f_kin: p_o + dt (a_xy . d) d if |p_o - p_r| <= eps_p and a_xy . d > 0, else p_o.

    d is the unit vector robot -> object. Leading dimensions of state and action broadcast.
    """
    return state[..., STATE.object_xy] + kinematic_displacement(state, action, dt, eps_p)


def object_distance(state: Tensor) -> Tensor:
    """|p_o - p_r|, shape (...): the prior pushes only where it is <= eps_p."""
    return torch.linalg.vector_norm(state[..., STATE.object_xy] - state[..., STATE.robot_xy], dim=-1)


def kinematic_displacement(state: Tensor, action: Tensor, dt: float, eps_p: float) -> Tensor:
    """f_kin(s, a) - p_o, shape (..., 2)."""
    delta = state[..., STATE.object_xy] - state[..., STATE.robot_xy]
    dist = object_distance(state)[..., None]
    # p_o == p_r gives d = 0, hence a . d = 0 and no motion, instead of NaN.
    d = delta / dist.clamp_min(torch.finfo(delta.dtype).tiny)
    speed = (action[..., 0:2] * d).sum(dim=-1, keepdim=True)
    pushing = (dist <= eps_p) & (speed > 0)
    return torch.where(pushing, dt * speed * d, 0.0)


def _state_features(state: Tensor) -> Tensor:
    """The state's MLP inputs: object position, robot relative to the object (world and object frame),
    headings as cos/sin, velocities; (..., 16)."""
    p_o, yaw_r, yaw_o = state[..., STATE.object_xy], state[..., STATE.robot_yaw], state[..., STATE.object_yaw]
    rel = state[..., STATE.robot_xy] - p_o
    c, s = torch.cos(yaw_o), torch.sin(yaw_o)
    rel_obj = torch.stack((c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]), dim=-1)
    heading = torch.stack((torch.cos(yaw_r), torch.sin(yaw_r), c, s), dim=-1)
    return torch.cat((p_o, rel, rel_obj, heading, state[..., STATE.velocities]), dim=-1)


def _features(state: Tensor, action: Tensor) -> Tensor:
    """MLP inputs: the state's features, then the action; (..., 19)."""
    return torch.cat((_state_features(state), action), dim=-1)


class DynamicsModel(nn.Module):
    """Mean of P(p'_o | s_h, a_h): kinematic = f_kin; learned = MLP; residual = f_kin + MLP.

    The MLP sees normalised features (running statistics, updated through `update_normalization`) and
    outputs a velocity v (m/s): its displacement contribution is dt * v. Its last layer starts at zero,
    so a fresh residual model equals the prior (CAIMAN starts as CAI-kinematic) and a fresh learned model
    predicts no motion (CAI 0). The residual MLP also sees the prior's velocity f_kin displacement / dt.
    """

    def __init__(
        self,
        kind: Kind,
        dt: float,
        eps_p: float,
        hidden_dims: list[int] | tuple[int, ...] = (128, 128),
        activation: str = "elu",
    ) -> None:
        super().__init__()
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, not {kind!r}")
        self.kind = kind
        self.dt = float(dt)
        self.eps_p = float(eps_p)
        self.hidden_dims = [int(h) for h in hidden_dims]
        self.activation = activation
        self.normalizer: EmpiricalNormalization | None = None
        self.mlp: MLP | None = None
        if kind != "kinematic":
            n_in = _features(torch.zeros(1, STATE_DIM), torch.zeros(1, ACTION_DIM)).shape[-1]
            n_in += OBJECT_DIM if kind == "residual" else 0
            self.normalizer = EmpiricalNormalization(n_in, eps=_NORM_EPS)
            self.mlp = MLP(n_in, OBJECT_DIM, self.hidden_dims, activation)
            nn.init.zeros_(self.mlp[-1].weight)
            nn.init.zeros_(self.mlp[-1].bias)

    @property
    def trainable(self) -> bool:
        return self.mlp is not None

    def config(self) -> dict:
        """Constructor arguments: `DynamicsModel(**model.config())` builds a model these weights fit."""
        return {
            "kind": self.kind,
            "dt": self.dt,
            "eps_p": self.eps_p,
            "hidden_dims": list(self.hidden_dims),
            "activation": self.activation,
        }

    def _inputs(self, state: Tensor, action: Tensor, prior: Tensor | None) -> Tensor:
        x = _features(state, action)
        if prior is not None:
            x = torch.cat((x, prior / self.dt), dim=-1)
        return x

    def displacement(self, state: Tensor, action: Tensor) -> Tensor:
        """Predicted p'_o - p_o, (..., 2); leading dimensions of state and action broadcast.

        CAI is translation invariant, so it uses this (finer in float32 than absolute positions).
        """
        shape = torch.broadcast_shapes(state.shape[:-1], action.shape[:-1])
        action = action.expand(*shape, ACTION_DIM)
        prior = None
        if self.kind != "learned":
            # state broadcasts: its direction and distance are computed once per state, not per action
            prior = kinematic_displacement(state, action, self.dt, self.eps_p)
        if self.mlp is None:
            return prior
        out = self._mlp_factored(state, action if prior is None else torch.cat((action, prior / self.dt), -1))
        out = out.mul_(self.dt)
        return out if prior is None else out.add_(prior)

    def _mlp_factored(self, state: Tensor, action_part: Tensor) -> Tensor:
        """The MLP on [state features, action part], with the first (affine) layer split in two so the
        state's part is computed once per state, not once per sampled action (CAI: N states x K actions).
        Same function as normalising the concatenation and applying the MLP."""
        xs = _state_features(state)
        ns = xs.shape[-1]
        norm = self.normalizer
        mean, std = norm._mean.squeeze(0), norm._std.squeeze(0) + norm.eps
        xs = (xs - mean[:ns]) / std[:ns]
        xa = (action_part - mean[ns:]) / std[ns:]
        first, *rest = list(self.mlp)
        h = F.linear(xa, first.weight[:, ns:]).add_(F.linear(xs, first.weight[:, :ns], first.bias))
        for layer in rest:
            # in place where autograd allows it (no_grad, as in CAI): same values, no new activations
            if isinstance(layer, nn.ReLU) and not (torch.is_grad_enabled() and h.requires_grad):
                h = h.relu_()
            else:
                h = layer(h)
        return h

    def forward(self, state: Tensor, action: Tensor) -> Tensor:
        """Predicted mean next object position p'_o, (..., 2)."""
        return state[..., STATE.object_xy] + self.displacement(state, action)

    @torch.no_grad()
    def update_normalization(self, state: Tensor, action: Tensor) -> None:
        """Fold a batch of (state, action) into the input statistics (no-op for the kinematic kind)."""
        if self.normalizer is None:
            return
        prior = (
            kinematic_displacement(state, action, self.dt, self.eps_p) if self.kind == "residual" else None
        )
        x = self._inputs(state, action, prior)
        was_training = self.normalizer.training
        self.normalizer.train()  # rsl-rl's normaliser ignores updates in eval mode
        self.normalizer.update(x.reshape(-1, x.shape[-1]))
        self.normalizer.train(was_training)


class ReplayBuffer:
    """Ring buffer of (state, action, next_xy) transitions; the oldest are overwritten when full."""

    def __init__(self, capacity: int, device: str | torch.device = "cpu") -> None:
        self.capacity = int(capacity)
        self.device = torch.device(device)
        self.state = torch.zeros(self.capacity, STATE_DIM, device=self.device)
        self.action = torch.zeros(self.capacity, ACTION_DIM, device=self.device)
        self.next_xy = torch.zeros(self.capacity, OBJECT_DIM, device=self.device)
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, state: Tensor, action: Tensor, next_xy: Tensor) -> None:
        """Append a batch: state (B, 12), action (B, 3), next_xy (B, 2)."""
        state, action, next_xy = (
            t.detach().reshape(-1, n).to(self.device, torch.float32)
            for t, n in ((state, STATE_DIM), (action, ACTION_DIM), (next_xy, OBJECT_DIM))
        )
        if not (state.shape[0] == action.shape[0] == next_xy.shape[0]):
            raise ValueError(f"batch sizes differ: {state.shape[0]}, {action.shape[0]}, {next_xy.shape[0]}")
        if state.shape[0] > self.capacity:  # only the newest fit
            state, action, next_xy = (
                state[-self.capacity :],
                action[-self.capacity :],
                next_xy[-self.capacity :],
            )
        idx = (self.pos + torch.arange(state.shape[0], device=self.device)) % self.capacity
        self.state[idx], self.action[idx], self.next_xy[idx] = state, action, next_xy
        self.pos = (self.pos + state.shape[0]) % self.capacity
        self.size = min(self.size + state.shape[0], self.capacity)

    def sample(self, batch_size: int, generator: torch.Generator) -> tuple[Tensor, Tensor, Tensor]:
        """Uniform with replacement over the stored transitions."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer")
        idx = torch.randint(0, self.size, (batch_size,), generator=generator, device=generator.device)
        idx = idx.to(self.device)
        return self.state[idx], self.action[idx], self.next_xy[idx]

    def state_dict(self) -> dict:
        n = self.size
        return {
            "capacity": self.capacity,
            "pos": self.pos,
            "size": n,
            "state": self.state[:n].clone(),
            "action": self.action[:n].clone(),
            "next_xy": self.next_xy[:n].clone(),
        }

    def load_state_dict(self, sd: dict) -> None:
        if sd["capacity"] != self.capacity:
            raise ValueError(f"buffer capacity {sd['capacity']} does not match {self.capacity}")
        n = sd["size"]
        self.state.zero_(), self.action.zero_(), self.next_xy.zero_()
        self.state[:n], self.action[:n], self.next_xy[:n] = sd["state"], sd["action"], sd["next_xy"]
        self.pos, self.size = sd["pos"], n


class DynamicsLearner:
    """A DynamicsModel of `kind` (hidden sizes from spec), its Adam optimiser and replay buffer.

    `update()` runs spec.updates_per_iteration gradient steps of spec.batch_size transitions once the
    buffer holds spec.warmup_transitions; the kinematic kind trains nothing but still reports its MSE.
    """

    def __init__(
        self,
        kind: Kind,
        spec: DynamicsTrainSpec,
        dt: float,
        eps_p: float,
        seed: int,
        device: str | torch.device = "cpu",
    ) -> None:
        self.device = torch.device(device)
        self.model = DynamicsModel(kind, dt, eps_p, spec.hidden_dims, spec.activation).to(self.device)
        if self.model.mlp is not None and spec.output_init == "default":
            # PyTorch's own initialisation of the last layer, drawn from torch's seeded global generator
            last = self.model.mlp[-1]
            with torch.no_grad():
                fresh = nn.Linear(last.in_features, last.out_features)
                last.weight.copy_(fresh.weight), last.bias.copy_(fresh.bias)
        self.spec = spec
        self.buffer = ReplayBuffer(spec.buffer_size, self.device)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(int(seed))
        self.optimizer = (
            torch.optim.Adam(self.model.parameters(), lr=spec.learning_rate) if self.model.trainable else None
        )

    def add(self, state: Tensor, action: Tensor, next_xy: Tensor) -> None:
        """Store transitions (s_h, achieved velocity, p'_o) and fold them into the input statistics."""
        # Rollouts run under inference_mode; tensors made there could never be updated in place later
        # (loading a checkpoint into the normaliser would fail), so the stored state is made outside it.
        if state.numel() == 0:  # e.g. every env of the step was unstable; empty stats would be NaN
            return
        with torch.inference_mode(False), torch.no_grad():
            state, action, next_xy = (t.to(self.device).clone() for t in (state, action, next_xy))
            self.buffer.add(state, action, next_xy)
            self.model.update_normalization(state.reshape(-1, STATE_DIM), action.reshape(-1, ACTION_DIM))

    def update(self) -> dict[str, float]:
        """Train (when warm) and report: dynamics/buffer always; dynamics/loss (the model's MSE, m^2,
        mean over the steps, summed over x and y) and dynamics/prior_loss (f_kin's MSE on the same
        batches) once the buffer holds warmup_transitions."""
        metrics = {"dynamics/buffer": float(len(self.buffer))}
        if len(self.buffer) == 0 or len(self.buffer) < self.spec.warmup_transitions:
            return metrics
        steps = max(self.spec.updates_per_iteration, 1) if self.optimizer else 1
        loss_sum = prior_sum = 0.0
        self.model.train()
        for _ in range(steps):
            state, action, next_xy = self.buffer.sample(self.spec.batch_size, self.generator)
            target = next_xy - state[:, STATE.object_xy]
            with torch.no_grad():
                prior = kinematic_displacement(state, action, self.model.dt, self.model.eps_p)
                prior_sum += (prior - target).square().sum(-1).mean().item()
            if self.optimizer is None or self.spec.updates_per_iteration == 0:
                with torch.no_grad():
                    loss = (self.model.displacement(state, action) - target).square().sum(-1).mean()
            else:
                loss = (self.model.displacement(state, action) - target).square().sum(-1).mean()
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
            loss_sum += loss.item()
        metrics["dynamics/loss"] = loss_sum / steps
        metrics["dynamics/prior_loss"] = prior_sum / steps
        return metrics

    def state_dict(self) -> dict:
        """Everything a resumed run needs to continue bit-identically."""
        return {
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict() if self.optimizer else None,
            "buffer": self.buffer.state_dict(),
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, sd: dict) -> None:
        self.model.load_state_dict(sd["model"])
        if self.optimizer is not None:
            self.optimizer.load_state_dict(sd["optimizer"])
        self.buffer.load_state_dict(sd["buffer"])
        self.generator.set_state(sd["generator"])

    def save_model(self, path: str | Path) -> None:
        """Write the network alone (weights, input statistics, constructor arguments)."""
        save_model(self.model, path)

    def load_model(self, path: str | Path) -> None:
        """Load weights saved by `save_model` (e.g. a residual from another task); the optimiser restarts."""
        sd = torch.load(path, map_location=self.device, weights_only=True)
        _check_compatible(self.model, sd["config"])
        self.model.load_state_dict(sd["state_dict"])
        if self.optimizer is not None:
            self.optimizer = torch.optim.Adam(self.model.parameters(), lr=self.spec.learning_rate)


def save_model(model: DynamicsModel, path: str | Path) -> None:
    """Save a DynamicsModel's weights and config to `path` (torch format)."""
    torch.save({"config": model.config(), "state_dict": model.state_dict()}, path)


def load_model(path: str | Path, map_location: str | torch.device = "cpu") -> DynamicsModel:
    """Build a fresh DynamicsModel from a file written by `save_model`."""
    sd = torch.load(path, map_location=map_location, weights_only=True)
    model = DynamicsModel(**sd["config"])
    model.load_state_dict(sd["state_dict"])
    return model


def _check_compatible(model: DynamicsModel, config: dict) -> None:
    mine = model.config()
    for key in ("kind", "hidden_dims", "activation"):
        if mine[key] != config[key]:
            raise ValueError(f"saved dynamics model has {key}={config[key]!r}, this one {mine[key]!r}")
