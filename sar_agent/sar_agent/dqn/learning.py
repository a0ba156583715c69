"""The learner's gradient steps: when they are due, their losses, the target copies, DQfD's
pre-training, and async_update's worker thread."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
import torch
from torch import nn

from sar_agent.replay import ReplayBatch, ReplayBuffer, SequenceBatch

from .config import TD_LOSSES, DQNConfig
from .losses import auxiliary_loss, large_margin_loss, random_shift, td_targets
from .networks import QNetwork, copy_weights
from .update_stats import UpdateMeter


class BackgroundUpdate:
    """async_update's one worker thread and its one update in flight."""

    def __init__(self, torch_threads: int) -> None:
        self._threads = torch_threads
        self.worker: ThreadPoolExecutor | None = None  # started by the first update: evaluation never starts it
        self._in_flight: Future[float] | None = None

    @property
    def running(self) -> bool:
        return self._in_flight is not None

    def start(self, update: Callable[[ReplayBatch | SequenceBatch], float],
              batch: ReplayBatch | SequenceBatch) -> None:
        if self.worker is None:
            # OpenMP's thread count is per thread: the worker sets its own, or it would use every core.
            self.worker = ThreadPoolExecutor(1, thread_name_prefix="dqn-update", initializer=torch.set_num_threads,
                                             initargs=(self._threads,))
        self._in_flight = self.worker.submit(update, batch)

    def wait(self) -> float | None:
        """The running update's loss once it is done; None if none runs."""
        if self._in_flight is None:
            return None
        loss = self._in_flight.result()
        self._in_flight = None
        return loss

    # The learner process's other calls (sar_agent.dqn.learner_process): nothing to do in a thread,
    # which works on the learner's own nets and optimizer.
    def prestart(self) -> None:
        """A training run begins: the thread starts with its first update."""

    def mark_stale(self) -> None:
        """The learner's training state changed outside the updates (resume, rewind, pre-training)."""

    def sync_target(self) -> None:
        """The target net just copied the online net."""

    def pull_state(self) -> None:
        """Before a checkpoint: the updates' optimizer and generator state into the learner."""

    def restart(self) -> None:
        """After a lost learner: start afresh."""

    def close(self) -> None:
        """The run is over."""
        if self.worker is not None:
            self.worker.shutdown(wait=True)
            self.worker = None


class LearningMixin:
    """DQNLearner's gradient steps, on the nets, optimizer, replay and counters DQNLearner sets up."""

    # Set by DQNLearner.__init__.
    cfg: DQNConfig
    online: QNetwork
    target: QNetwork
    actor: QNetwork
    optimizer: torch.optim.Optimizer
    background: BackgroundUpdate  # or a LearnerProcess (learner_process), which has the same calls
    learner_process: bool
    replay: ReplayBuffer
    updates: UpdateMeter
    augment_rng: np.random.Generator
    aux_size: int
    env_steps: int
    gradient_steps: int
    last_train_env_step: int
    last_target_sync_env_step: int

    def train_step_if_due(self) -> float | None:
        """One gradient step when due, and the target copy when due.

        Returns the loss of the update that finished here (with async_update: the one started at
        the previous call that trained), or None.
        """
        losses = []
        if self._train_due():
            self.last_train_env_step = self.env_steps
            losses.append(self.settle())  # one update at a time, in order
            batch = self.sample_batch()
            if self.cfg.async_update or self.learner_process:
                self.background.start(self.train_step, batch)
                if not self.cfg.async_update:  # the learner process, synchronously: wait at once
                    losses.append(self.settle())
            else:
                losses.append(self.train_step(batch))
        # Counted in env steps and independent of training: a copy every
        # target_update_interval env steps, even if some calls were skipped.
        interval = self.cfg.target_update_interval
        if self.env_steps // interval > self.last_target_sync_env_step // interval:
            losses.append(self.settle())  # the target copies the online net after every update so far
            self.sync_target()
        landed = [loss for loss in losses if loss is not None]
        return float(np.mean(landed)) if landed else None

    def settle(self) -> float | None:
        """Waits for a background update (async_update), then acts with its weights; returns its loss.

        The trainer calls it at every episode end, so checkpoints and resumed runs see the same state.
        """
        loss = self.background.wait()
        if loss is not None:
            copy_weights(self.online, self.actor)
        return loss

    def _train_due(self) -> bool:
        return (
            self.env_steps >= self.cfg.learning_starts
            and len(self.replay) >= self.cfg.batch_size
            and self.env_steps % self.cfg.train_frequency == 0
            and self.env_steps != self.last_train_env_step
        )

    def sample_batch(self) -> ReplayBatch | SequenceBatch:
        """One batch of what train_step learns from: transitions, or sequences for a recurrent net."""
        if not self.cfg.memory_size:
            return self.replay.sample(self.cfg.batch_size)
        return self.replay.sample_sequences(self.cfg.batch_size, self.cfg.burn_in + self.cfg.sequence_length)

    def sync_target(self) -> None:
        self.target.load_state_dict(self.online.state_dict())
        self.last_target_sync_env_step = self.env_steps
        self.background.sync_target()

    def train_step(self, batch: ReplayBatch | SequenceBatch) -> float:
        """Sample given: (augment), no_grad target, gather Q(s, a), loss, backward, clip, step."""
        if isinstance(batch, SequenceBatch):
            return self._optimize(*self._sequence_loss(batch))
        observations = random_shift(batch.observations, self.cfg.augment_shift, self.augment_rng)
        next_observations = random_shift(batch.next_observations, self.cfg.augment_shift, self.augment_rng)
        with torch.no_grad():
            next_q_target = self.target(next_observations)
            next_q_online = self.online(next_observations) if self.cfg.double_q else next_q_target
            targets = td_targets(batch.rewards, batch.discounts, next_q_online, next_q_target, self.cfg.double_q)
        if self.aux_size:
            q_values, aux_predictions = self.online.forward_with_aux(observations)
        else:
            q_values = self.online(observations)
        q_taken = q_values.gather(1, batch.actions.unsqueeze(1)).squeeze(1)
        td_loss = TD_LOSSES[self.cfg.loss](q_taken, targets)
        loss = td_loss
        if self.aux_size:
            assert batch.aux_targets is not None
            loss = loss + self.cfg.aux_weight * auxiliary_loss(aux_predictions, batch.aux_targets)
        supervised = self._large_margin_term(q_values, batch)
        if supervised is not None:
            loss = loss + supervised
        return self._optimize(loss, td_loss, q_values.detach().max(dim=1).values.mean())

    def _large_margin_term(self, q_values: torch.Tensor, batch: ReplayBatch) -> torch.Tensor | None:
        """demo_weight times DQfD's J_E over the planner's labels (teacher_labels), else over the
        demonstrations (demo_episodes); None when the batch has neither to learn from."""
        if self.cfg.teacher_labels and batch.teacher_actions is not None:  # None: a batch made by hand
            return self._label_margin(q_values, batch.teacher_actions)
        if self.cfg.demo_episodes and batch.demonstration is not None:
            return self.cfg.demo_weight * large_margin_loss(q_values, batch.actions, batch.demonstration,
                                                            self.cfg.demo_margin)
        return None

    def _label_margin(self, q_values: torch.Tensor, labels: torch.Tensor, valid: torch.Tensor | None = None
                      ) -> torch.Tensor:
        """demo_weight times J_E over the samples with a teacher's label (-1: none), of those ``valid``."""
        labelled = labels >= 0 if valid is None else (labels >= 0) & valid
        return self.cfg.demo_weight * large_margin_loss(q_values, labels.clamp(min=0), labelled, self.cfg.demo_margin)

    def pretrain(self) -> list[float]:
        """DQfD's pre-training: demo_pretrain_steps gradient steps on replay, the target net copied every
        target_update_interval // train_frequency of them; their losses. The trainer calls it once,
        right after the last demonstration episode."""
        self.settle()
        self.background.pull_state()  # the steps below continue from the updates so far, here
        self.background.mark_stale()
        copy_every = max(1, self.cfg.target_update_interval // self.cfg.train_frequency)
        losses = []
        for step in range(1, self.cfg.demo_pretrain_steps + 1):
            losses.append(self.train_step(self.sample_batch()))
            if step % copy_every == 0:
                self.sync_target()
        if self.actor is not self.online:
            copy_weights(self.online, self.actor)
        return losses

    def _sequence_loss(self, batch: SequenceBatch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The loss of a recurrent net over the last sequence_length steps of each sequence (the TD
        loss, plus the large-margin loss over the teacher's labels with teacher_labels), the TD loss,
        and the mean max-Q over those steps.

        Both nets unroll from a zero state at each sequence's first valid step; the first burn_in
        steps only warm the online state up (no gradient, no loss: R2D2's burn-in). The bootstrap
        value of step t is the target net's one step further on, from its state after t, with
        next_obs (n steps on: for n > 1 the state skips the n - 1 frames between).
        """
        burn_in = self.cfg.burn_in
        valid = batch.valid
        # Zero state before the window and after a padded (invalid) step, i.e. at the first valid one.
        resets = torch.cat([torch.ones_like(valid[:, :1]), ~valid[:, :-1]], dim=1)
        learned = slice(burn_in, None)
        next_images = batch.next_observations[:, learned].flatten(0, 1)
        with torch.no_grad():
            _, target_states = self.target.unroll(batch.observations, resets)
            next_q_target, _ = self.target.step(next_images, target_states[:, learned].flatten(0, 1))
            start = None
            if burn_in:
                _, warm = self.online.unroll(batch.observations[:, :burn_in], resets[:, :burn_in])
                start = warm[:, -1]
        q_values, online_states = self.online.unroll(batch.observations[:, learned], resets[:, learned], start)
        with torch.no_grad():
            next_q_online = (self.online.step(next_images, online_states.detach().flatten(0, 1))[0]
                             if self.cfg.double_q else next_q_target)
            targets = td_targets(batch.rewards[:, learned].flatten(), batch.discounts[:, learned].flatten(),
                                 next_q_online, next_q_target, self.cfg.double_q)
        q_taken = q_values.flatten(0, 1).gather(1, batch.actions[:, learned].reshape(-1, 1)).squeeze(1)
        errors = TD_LOSSES[self.cfg.loss](q_taken, targets, reduction="none")
        mask = valid[:, learned].flatten().float()
        loss = (errors * mask).sum() / mask.sum()  # every sequence's last step is valid: never 0/0
        max_q = (q_values.detach().flatten(0, 1).max(dim=1).values * mask).sum() / mask.sum()
        if self.cfg.teacher_labels and batch.teacher_actions is not None:  # DAgger's labels, as _large_margin_term
            supervised = self._label_margin(q_values.flatten(0, 1), batch.teacher_actions[:, learned].flatten(),
                                            valid[:, learned].flatten())
            return loss + supervised, loss, max_q
        return loss, loss, max_q

    def _optimize(self, loss: torch.Tensor, td_loss: torch.Tensor, max_q: torch.Tensor) -> float:
        """Backward, clip, step; the update's measures go to ``updates`` (read-only: the same step without them)."""
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.cfg.max_grad_norm is not None:
            grad_norm = nn.utils.clip_grad_norm_(self.online.parameters(), self.cfg.max_grad_norm)
        else:
            grad_norm = nn.utils.get_total_norm([p.grad for p in self.online.parameters() if p.grad is not None])
        self.optimizer.step()
        self.gradient_steps += 1
        value = float(loss.item())
        self.updates.add(value, float(td_loss.item()), float(max_q.item()), float(grad_norm.item()))
        return value
