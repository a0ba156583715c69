"""What a gradient step computes from a batch: TD targets, the auxiliary and large-margin losses, and
the random shift of its images (DrQ)."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def td_targets(
    rewards: torch.Tensor,
    discounts: torch.Tensor,
    next_q_online: torch.Tensor,
    next_q_target: torch.Tensor,
    double_q: bool,
) -> torch.Tensor:
    """r + discount * Q'(s', a*). Double DQN picks a* with the online net and evaluates it
    with the target net (van Hasselt et al. 2016); vanilla DQN takes the target net's max."""
    if double_q:
        best_actions = next_q_online.argmax(dim=1, keepdim=True)
        next_values = next_q_target.gather(1, best_actions).squeeze(1)
    else:
        next_values = next_q_target.max(dim=1).values
    return rewards + discounts * next_values


def auxiliary_loss(predictions: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """MSE on the regression targets (bearing cos/sin, distance) plus binary cross-entropy on the
    last one (in the view cone), over the samples whose ground truth is known (not NaN)."""
    known = torch.isfinite(targets).all(dim=1)
    if not bool(known.any()):
        return predictions.sum() * 0.0  # keeps the graph, adds nothing
    predictions, targets = predictions[known], targets[known]
    regression = F.mse_loss(predictions[:, :-1], targets[:, :-1])
    in_view = F.binary_cross_entropy_with_logits(predictions[:, -1], targets[:, -1])
    return regression + in_view


def large_margin_loss(q_values: torch.Tensor, actions: torch.Tensor, demonstration: torch.Tensor,
                      margin: float) -> torch.Tensor:
    """DQfD's supervised loss J_E = max_a [Q(s,a) + l(a_E,a)] - Q(s,a_E), with l = ``margin`` but 0 at
    the demonstrated action a_E (``actions``), averaged over the samples flagged in ``demonstration``
    (0 when there are none)."""
    expert = actions.unsqueeze(1)
    margins = torch.full_like(q_values, margin).scatter(1, expert, 0.0)
    per_sample = (q_values + margins).max(dim=1).values - q_values.gather(1, expert).squeeze(1)
    mask = demonstration.float()
    return (per_sample * mask).sum() / mask.sum().clamp(min=1.0)


def random_shift(images: torch.Tensor, pad: int, rng: np.random.Generator) -> torch.Tensor:
    """Each uint8 N,H,W,C image edge-padded by ``pad`` pixels and cropped back to H,W at a random
    offset in [0, 2*pad] per axis (DrQ's random shift); all channels of an image move together."""
    if pad == 0:
        return images
    count, height, width, _ = images.shape
    padded = np.pad(images.numpy(), ((0, 0), (pad, pad), (pad, pad), (0, 0)), mode="edge")
    row_offsets, col_offsets = rng.integers(0, 2 * pad + 1, size=(2, count))
    shifted = np.empty(images.shape, dtype=np.uint8)
    # One slice copy per image: 4-5x faster than a single fancy-indexed gather of the same pixels.
    for k, (row, col) in enumerate(zip(row_offsets, col_offsets)):
        shifted[k] = padded[k, row:row + height, col:col + width]
    return torch.from_numpy(shifted)
