"""The shipped policy file: the actor's weights, its observation normaliser and metadata.

A plain `torch.save` dict (no pickled classes, loads with `weights_only=True`) so the file stays
small, readable and independent of the training run; the MLP is rebuilt from the metadata with
rsl-rl's own `MLP`, so the deployed network is exactly the trained one. A recurrent actor
(steering_actor.SteeringRNNModel with a GRU) adds an `rnn` entry: the GRU's weights, run before
the MLP head; its hidden state is the caller's, one per arm, zero at an episode's start.
"""

from __future__ import annotations

import importlib.resources
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.modules import MLP
from torch import nn

from fleetcal.cells.steered_mdp import ACTION_DIM, OBS_DIM, WINDOW_ACTION_DIM

FORMAT = "fleetcal-rl-policy/2"
SHIPPED_NAME = "calibration_policy.pt"


def shipped_checkpoint() -> Path:
    """Path of the checkpoint shipped inside the package (may not exist in a dev tree)."""
    return Path(str(importlib.resources.files("fleetcal.policies.checkpoints") / SHIPPED_NAME))


def git_commit(cwd: Path | None = None) -> str:
    """HEAD commit (with '+dirty' when the tree has changes), or 'unknown' outside git."""
    here = cwd or Path(__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha + ("+dirty" if dirty else "")


class ActorPolicy(nn.Module):
    """Deterministic actor: normalise the observation, run the (GRU and) MLP, output the action
    mean (the EKF steering of steered_mdp; zero = the default filter). Feed-forward:
    forward(obs) -> action; recurrent: forward(obs, h) -> (action, h), h (layers, batch, H)."""

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        hidden_dims: list[int],
        activation: str,
        eps: float,
        rnn_hidden: int = 0,
        rnn_layers: int = 1,
    ) -> None:
        super().__init__()
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))
        self.eps = eps
        self.gru = nn.GRU(obs_dim, rnn_hidden, rnn_layers) if rnn_hidden else None
        self.mlp = MLP(rnn_hidden or obs_dim, action_dim, hidden_dims, activation)

    @property
    def recurrent(self) -> bool:
        return self.gru is not None

    def initial_state(self, batch: int) -> torch.Tensor:
        assert self.gru is not None
        return torch.zeros(self.gru.num_layers, batch, self.gru.hidden_size)

    def forward(
        self, obs: torch.Tensor, h: torch.Tensor | None = None
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        x = (obs - self.obs_mean) / (self.obs_std + self.eps)
        if self.gru is None:
            return self.mlp(x)
        out, h_new = self.gru(x.unsqueeze(0), h if h is not None else self.initial_state(len(x)))
        return self.mlp(out.squeeze(0)), h_new


_NUMPY_ACTIVATIONS = {
    "elu": lambda z: np.where(z > 0, z, np.expm1(np.minimum(z, 0.0))),
    "relu": lambda z: np.maximum(z, 0.0),
    "tanh": np.tanh,
}


class NumpyActor:
    """The same deterministic actor in float32 numpy, for the control loop: one tiny
    forward pass, no torch thread pool to wait on when the cores are busy (torch's p99 was
    ~30 ms on a loaded 2-core machine, numpy's stays well under 1 ms)."""

    def __init__(self, policy: ActorPolicy, activation: str) -> None:
        if activation not in _NUMPY_ACTIVATIONS:
            raise ValueError(f"no numpy form of activation {activation!r}")
        self.act = _NUMPY_ACTIVATIONS[activation]
        layers = [m for m in policy.mlp if isinstance(m, nn.Linear)]
        self.weights = [
            (m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in layers
        ]
        self.mean = policy.obs_mean.numpy().copy()
        self.scale = (policy.obs_std + policy.eps).numpy().copy()
        self.gru: list[tuple[np.ndarray, ...]] = []
        self.hidden = 0
        if policy.gru is not None:
            g, self.hidden = policy.gru, policy.gru.hidden_size
            arr = lambda n: getattr(g, n).detach().numpy().copy()  # noqa: E731
            names = ("weight_ih_l{}", "bias_ih_l{}", "weight_hh_l{}", "bias_hh_l{}")
            self.gru = []
            for k in range(g.num_layers):
                w_ih, b_ih, w_hh, b_hh = (arr(n.format(k)) for n in names)
                self.gru.append((w_ih.T.copy(), b_ih, w_hh.T.copy(), b_hh))

    @property
    def recurrent(self) -> bool:
        return bool(self.gru)

    def initial_state(self, batch: int) -> np.ndarray:
        return np.zeros((len(self.gru), batch, self.hidden), np.float32)

    def _head(self, h: np.ndarray) -> np.ndarray:
        for i, (w, b) in enumerate(self.weights):
            h = h @ w + b
            if i < len(self.weights) - 1:
                h = self.act(h)
        return h

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.gru:
            raise TypeError("a recurrent actor needs its hidden state: use step(obs, h)")
        obs = np.asarray(obs, np.float32)
        return self._head((obs - self.mean) / self.scale)

    def step(self, obs: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One recurrent decision: (action, new hidden state) as torch.nn.GRU computes them."""
        x = (np.asarray(obs, np.float32) - self.mean) / self.scale
        h_new = np.empty_like(h)
        H = self.hidden
        sig = lambda v: 1.0 / (1.0 + np.exp(-v))  # noqa: E731
        for k, (w_ih, b_ih, w_hh, b_hh) in enumerate(self.gru):
            gi, gh = x @ w_ih + b_ih, h[k] @ w_hh + b_hh
            r = sig(gi[:, :H] + gh[:, :H])
            z = sig(gi[:, H : 2 * H] + gh[:, H : 2 * H])
            n = np.tanh(gi[:, 2 * H :] + r * gh[:, 2 * H :])
            h_new[k] = x = (1.0 - z) * n + z * h[k]
        return self._head(x), h_new


def save_actor(actor: Any, path: str | Path, metadata: dict[str, Any]) -> Path:
    """Write an rsl-rl MLPModel actor (its MLP + obs normaliser) with metadata to `path`."""
    norm = actor.obs_normalizer
    if isinstance(norm, nn.Identity):
        mean, std, eps = torch.zeros(actor.obs_dim), torch.ones(actor.obs_dim), 0.0
    else:
        mean, std, eps = norm.mean, norm.std, float(norm.eps)
    mlp_state = {
        k: v.detach().to("cpu", torch.float32).clone() for k, v in actor.mlp.state_dict().items()
    }
    rnn = getattr(actor, "rnn", None)
    rnn_entry = None
    if rnn is not None:
        if not isinstance(rnn.rnn, nn.GRU):
            raise ValueError("only GRU recurrent actors can be exported (numpy and ONNX forms)")
        rnn_entry = {
            "hidden": int(rnn.rnn.hidden_size),
            "layers": int(rnn.rnn.num_layers),
            "state": {k: v.detach().cpu().float().clone() for k, v in rnn.rnn.state_dict().items()},
        }
    payload = {
        "format": FORMAT,
        "obs_dim": int(actor.obs_dim),
        "action_dim": int([v for k, v in mlp_state.items() if k.endswith("weight")][-1].shape[0]),
        "mlp": mlp_state,
        "obs_mean": mean.detach().cpu().float(),
        "obs_std": std.detach().cpu().float(),
        "obs_eps": eps,
        "metadata": metadata,
    }
    if rnn_entry is not None:
        payload["rnn"] = rnn_entry
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(payload, path)
    return path


def read_checkpoint(path: Path, fmt: str, what: str, command: str) -> dict[str, Any]:
    """The saved dict of a fleetcal file of format fmt; a missing file names the command
    that writes one, a foreign one the format expected."""
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path} (train one with `{command}`)")
    data = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(data, dict) or data.get("format") != fmt:
        raise ValueError(f"{path}: not a fleetcal {what} (expected {fmt}){_hint(data, fmt)}")
    return data


def _hint(data: object, fmt: str) -> str:
    """What a foreign file most likely is, and the file to use instead."""
    if not isinstance(data, dict):
        return ""
    found = str(data.get("format", ""))
    if found.split("/")[0] == fmt.split("/")[0]:  # the same kind of file, another version
        return f"; this file is {found}, another version of the format: train it again"
    if "actor_state_dict" in data:
        return "; this is an rsl-rl model_*.pt: use the run's calibration_policy.pt"
    if found.startswith("fleetcal-rl-policy"):
        return "; this is an RL policy checkpoint (kind rl, not rl_bank)"
    if found.startswith("fleetcal-bank-selector"):
        return "; this is a bank selector (kind rl_bank; export --bank-selector)"
    return ""


def load_actor(path: str | Path) -> tuple[ActorPolicy, dict[str, Any]]:
    """Rebuild the deterministic actor; errors name the file and what does not match."""
    path = Path(path)
    data = read_checkpoint(path, FORMAT, "RL policy checkpoint", "fleetcal train")
    if data["obs_dim"] != OBS_DIM or data["action_dim"] not in (ACTION_DIM, WINDOW_ACTION_DIM):
        raise ValueError(
            f"{path}: trained for OBS_DIM={data['obs_dim']}, ACTION_DIM={data['action_dim']}; "
            f"this fleetcal has OBS_DIM={OBS_DIM}, ACTION_DIM={ACTION_DIM} or "
            f"{WINDOW_ACTION_DIM} (retrain the policy)"
        )
    meta = data["metadata"]
    rnn = data.get("rnn")
    policy = ActorPolicy(
        OBS_DIM,
        int(data["action_dim"]),
        list(meta["hidden_dims"]),
        str(meta["activation"]),
        data["obs_eps"],
        int(rnn["hidden"]) if rnn else 0,
        int(rnn["layers"]) if rnn else 1,
    )
    policy.mlp.load_state_dict(data["mlp"])
    if rnn:
        policy.gru.load_state_dict(rnn["state"])
    policy.obs_mean.copy_(data["obs_mean"])
    policy.obs_std.copy_(data["obs_std"])
    policy.eval()
    return policy, meta
