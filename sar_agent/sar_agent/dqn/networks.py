"""The Q-network (encoders, Q heads, optional GRU memory) and helpers on its weights."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import ENCODERS


class QNetwork(nn.Module):
    """A CNN encoder (``small``: "simpler than Mnih's"; ``nature``) and Q heads: uint8 N,H,W,C images
    -> N,A Q-values. With ``memory_size`` a GRU cell sits between them and the net steps through
    time (``step``, ``unroll``) instead of taking one image at a time (``forward``)."""

    def __init__(self, image_shape: tuple[int, int, int], num_actions: int, dueling: bool,
                 aux_outputs: int = 0, encoder: str = "small", memory_size: int = 0) -> None:
        super().__init__()
        height, width, channels = image_shape
        self.image_shape = image_shape
        self.dueling = dueling
        self.features = _encoder(encoder, channels, image_shape)
        with torch.no_grad():
            flat_size = self.features(torch.zeros(1, channels, height, width)).shape[1]
        head_size = memory_size or flat_size
        if dueling:
            self.value_head = _mlp_head(head_size, 1)
            self.advantage_head = _mlp_head(head_size, num_actions)
        else:
            self.q_head = _mlp_head(head_size, num_actions)
        # Created last, so the Q-network's initial weights do not depend on whether they exist.
        self.aux_head = _mlp_head(flat_size, aux_outputs) if aux_outputs else None
        self.memory = nn.GRUCell(flat_size, memory_size) if memory_size else None

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if self.memory is not None:
            raise RuntimeError("a recurrent QNetwork steps through time: use step() or unroll()")
        return self._q_values(self._features(images))

    def initial_state(self, count: int) -> torch.Tensor:
        """The zero state every episode starts from (count, memory_size)."""
        assert self.memory is not None
        return torch.zeros(count, self.memory.hidden_size)

    def step(self, images: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One time step: N,H,W,C images and N,M states -> N,A Q-values and the N,M states after them."""
        assert self.memory is not None
        state = self.memory(self._features(images), state)
        return self._q_values(state), state

    def unroll(self, images: torch.Tensor, resets: torch.Tensor,
               state: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """N,T,H,W,C images in time order -> N,T,A Q-values and the N,T,M states after each step. The
        state is set to zero before step t of sequence n where ``resets[n, t]`` (N,T bool); ``state``
        (N,M) is the one before the first step (default: zero)."""
        assert self.memory is not None
        count, steps = images.shape[:2]
        # The encoder and the cell's input weights see all N*T images at once; only the recurrence
        # runs step by step (GRUCell's equations, with its own weights).
        cell = self.memory
        features = self._features(images.flatten(0, 1))
        inputs = F.linear(features, cell.weight_ih, cell.bias_ih).unflatten(0, (count, steps))
        state = self.initial_state(count) if state is None else state
        keep = (~resets).float().unsqueeze(2)
        states = []
        for t in range(steps):
            state = state * keep[:, t]
            reset_in, update_in, new_in = inputs[:, t].chunk(3, dim=1)
            reset_h, update_h, new_h = F.linear(state, cell.weight_hh, cell.bias_hh).chunk(3, dim=1)
            reset_gate = torch.sigmoid(reset_in + reset_h)
            update_gate = torch.sigmoid(update_in + update_h)
            candidate = torch.tanh(new_in + reset_gate * new_h)
            state = (1 - update_gate) * candidate + update_gate * state
            states.append(state)
        stacked = torch.stack(states, dim=1)
        return self._q_values(stacked.flatten(0, 1)).unflatten(0, (count, steps)), stacked

    def forward_with_aux(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Q-values and the auxiliary head's predictions (raw: the in-view output is a logit)."""
        if self.aux_head is None:
            raise RuntimeError("this QNetwork has no auxiliary head")
        features = self._features(images)
        return self._q_values(features), self.aux_head(features)

    def _features(self, images: torch.Tensor) -> torch.Tensor:
        # Scale and reorder inside the net so replay and act() can keep compact uint8 NHWC.
        return self.features(images.permute(0, 3, 1, 2).float() / 255.0)

    def _q_values(self, features: torch.Tensor) -> torch.Tensor:
        if not self.dueling:
            return self.q_head(features)
        advantages = self.advantage_head(features)
        # Subtracting the mean advantage makes V and A identifiable (Wang et al. 2016).
        return self.value_head(features) + advantages - advantages.mean(dim=1, keepdim=True)

    def parameter_count(self) -> int:
        return sum(p.numel() for p in self.parameters())


def _encoder(name: str, channels: int, image_shape: tuple[int, int, int]) -> nn.Sequential:
    if name == "small":
        return nn.Sequential(
            nn.Conv2d(channels, 16, kernel_size=5, stride=2), nn.ReLU(),
            nn.Conv2d(16, 32, kernel_size=3, stride=2), nn.ReLU(),
            nn.Conv2d(32, 32, kernel_size=3, stride=1), nn.ReLU(),
            nn.Flatten())
    if name == "nature":
        convolutions = nn.Sequential(
            nn.Conv2d(channels, 32, kernel_size=8, stride=4), nn.ReLU(),
            nn.Conv2d(32, 64, kernel_size=4, stride=2), nn.ReLU(),
            nn.Conv2d(64, 64, kernel_size=3, stride=1), nn.ReLU(),
            nn.Flatten())
        with torch.no_grad():
            flat_size = convolutions(torch.zeros(1, channels, *image_shape[:2])).shape[1]
        return nn.Sequential(*convolutions, nn.Linear(flat_size, 512), nn.ReLU())
    raise ValueError(f"unknown encoder {name!r}; known: {', '.join(ENCODERS)}")


def _mlp_head(in_features: int, out_features: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_features, 128), nn.ReLU(), nn.Linear(128, out_features))


def copy_weights(source: nn.Module, destination: nn.Module) -> None:
    """In-place copy of every parameter and buffer (what load_state_dict does, without its Python overhead:
    it runs after every update with async_update)."""
    with torch.no_grad():
        for src, dst in zip(source.parameters(), destination.parameters(), strict=True):
            dst.copy_(src)
        for src, dst in zip(source.buffers(), destination.buffers(), strict=True):
            dst.copy_(src)


def describe_network(net: QNetwork) -> str:
    """Layer listing plus parameter count, for the start-of-run log."""
    return f"{net}\ninput (H, W, C) = {net.image_shape}, parameters = {net.parameter_count():,}"
