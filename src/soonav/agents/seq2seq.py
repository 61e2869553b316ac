"""Sequence-to-sequence followers over the panoramic action space: Speaker-Follower, RCM and AuxRN.

One recurrent follower: attend over the panorama with the previous state, an LSTM cell over
(attended view, previous action), cross-modal attention over the words, scores for STOP and
each neighbour. The methods add their own parts:

- Speaker-Follower: imitation (teacher forcing and sampled actions); speaker-augmented training
  items (``agent.augment``, written by ``soonav data augment``); pragmatic inference
  (``agent.pragmatic_candidates=K`` routes rescored by the speaker of ``agent.speaker``).
- RCM: imitation plus A2C whose reward adds the intrinsic reward of a matching critic, the
  likelihood per word of the instruction given the trajectory (a speaker: its own, trained
  alongside, or ``agent.speaker``'s); self-supervised imitation of its best rollout by the
  critic (``agent.sil``).
- AuxRN: RCM's losses (without the critic) plus its four auxiliary tasks: trajectory retelling,
  progress estimation, angle prediction and trajectory-instruction matching (``agents.auxiliary``).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from soonav.agents.auxiliary import AuxiliaryTasks
from soonav.agents.base import (
    ActedRows,
    LearnedAgent,
    Rollout,
    StepOutput,
    Trace,
    scatter_rows,
    stack_padded,
    trace_active,
)
from soonav.agents.encoders import ActionScorer, CandidateEncoder, CrossModalAttention
from soonav.agents.losses import imitation_loss
from soonav.agents.speaker import SpeakerModel, SpeakerScorer, load_speaker
from soonav.agents.text import instruction_text
from soonav.config import ConfigError
from soonav.datasets.episode import Episode
from soonav.datasets.fao import load_fao_episodes
from soonav.env import STOP, Observation, SoonEnv
from soonav.evaluation.trajectory import Trajectory


class Follower(LearnedAgent):
    """Speaker-Follower style: imitation with teacher forcing and with sampled actions (``agent.feedback``)."""

    name = "speaker_follower"
    defaults = {"il": 1.0, "rl": 0.0, "ge": 0.0, "loc": 1.0, "aux": 0.0, "stop": 1.0}

    def build(self, h: int) -> None:
        self.cands = CandidateEncoder(self.view_dim + self.angle_dim, h, self.config.dropout)
        self.cell = nn.LSTMCell(2 * h, h)
        self.cross = CrossModalAttention(h)
        self.scorer = ActionScorer(h)
        self.value_head = nn.Linear(h, 1)
        self.travel = nn.Linear(2, h) if self.config.travel else None  # as GBE's: metres to each candidate
        self.build_speaker()

    def with_travel(self, cands: torch.Tensor, distance: np.ndarray) -> torch.Tensor:
        """Candidate encodings plus the embedding of their distance (``agent.travel``; GBE's travel embedding)."""
        if self.travel is None:
            return cands
        d = torch.from_numpy(np.ascontiguousarray(distance, dtype=np.float32)).to(cands.device).unsqueeze(-1)
        return cands + self.travel(torch.cat([d / 10.0, 1.0 / (1.0 + d)], dim=-1))

    def stop_candidate(self, attended: torch.Tensor) -> torch.Tensor | None:
        """``agent.stop_scoring=current_node``: STOP scored like a move to where the agent stands (its attended
        panorama, at distance 0), as GBE scores it; None: the constant learned STOP."""
        if self.config.stop_scoring != "current_node":
            return None
        return self.with_travel(attended, np.zeros(attended.shape[:-1], dtype=np.float32))

    def record_distance(self, obs: Observation) -> None:
        """Keep the candidates' distances for the replay."""
        if self.trace is not None:
            self.trace.steps[-1]["distance"] = obs.cand_distance

    def reset(self, episodes: list[Episode]) -> None:
        super().reset(episodes)
        self.h = self.summary
        self.c = torch.zeros_like(self.summary)
        self.prev = torch.zeros_like(self.summary)

    def step(self, obs: Observation) -> StepOutput:
        """One decision for the episodes still going (a finished episode's row: -1e9 logits, zero outputs, its
        recurrent state left as it was: nothing reads it again)."""
        b = len(obs)
        rows = np.flatnonzero(~obs.done)
        whole = len(rows) == b
        at = None if whole else torch.from_numpy(rows).to(self.device)

        def mine(x: torch.Tensor) -> torch.Tensor:  # the acting episodes' rows of a [B, ...] tensor
            return x if at is None else x[at]

        def whole_batch(x: torch.Tensor, fill: float = 0.0) -> torch.Tensor:  # back to [B, ...]
            return x if at is None else scatter_rows(x, at, b, fill)

        views, cands = self.encode(obs, None if whole else rows)  # [R, 36, H], [R, K, H]
        self.record_distance(obs)
        cands = self.with_travel(cands, obs.cand_distance[rows])
        attended = self.drop(self.views(views, mine(self.h)), "pool", None if whole else rows)
        h, c = self.cell(torch.cat([attended, mine(self.prev)], 1), (mine(self.h), mine(self.c)))
        self.h, self.c = (h, c) if whole else (self.h.index_copy(0, at, h), self.c.index_copy(0, at, c))
        state = self.cross(h, mine(self.ctx), mine(self.ctx_mask))
        mask = torch.from_numpy(obs.cand_mask[rows]).to(self.device)
        logits = whole_batch(self.scorer(state, cands, mask, self.stop_candidate(attended)), -1e9)
        nodes = np.concatenate([np.full((b, 1), -1, dtype=np.int64), obs.cand_node], axis=1)
        angle4 = obs.cand_feature[:, :, self.feature_dim : self.feature_dim + 4]
        extra = {"cands": whole_batch(cands), "h": self.h, "angle4": angle4}
        if self.trace is not None:  # a traced rollout only chooses: its replay computes the state, views and value
            return StepOutput(logits, nodes, None, None, None, extra)
        value = self.value_head(state).squeeze(1)
        return StepOutput(logits, nodes, whole_batch(state), whole_batch(views), whole_batch(value), extra)

    def lean_step(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        self.record_inputs(obs)
        self.record_distance(obs)
        b = len(obs)
        nodes = np.concatenate([np.full((b, 1), -1, dtype=np.int64), obs.cand_node], axis=1)
        return nodes, np.concatenate([np.ones((b, 1), dtype=bool), obs.cand_mask], axis=1)

    def chose(self, out: StepOutput, actions: np.ndarray) -> None:
        cands = out.extra["cands"]
        with_stop = torch.cat([torch.zeros_like(cands[:, :1]), cands], 1)
        index = torch.from_numpy(np.asarray(actions)).to(cands.device)
        self.prev = with_stop[torch.arange(len(index), device=cands.device), index]
        out.extra.update(chosen=self.prev, choice=np.asarray(actions))

    def attend_acting(self, views: torch.Tensor, query: torch.Tensor, who: np.ndarray) -> torch.Tensor:
        """The attended panoramas ``[B, H]`` of the episodes ``who`` (ascending) whose projected views ``[len(who),
        36, H]`` these are, under their rows of ``query [B, H]``; zero for the others (what attending over zero views
        gives)."""
        if len(who) == len(query):
            return self.views(views, query)
        rows = torch.from_numpy(who).to(query.device)
        return scatter_rows(self.views(views, query[rows]), rows, len(query))

    def replay(self, trace: Trace) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, ActedRows, list[dict]]:
        """All steps: encodings, cross-modal attention and scores batched over time; only the attention
        over the views (its query is the previous state, over the episodes still acting) and the LSTM cell run
        step by step. Views and candidates are encoded where an episode acted only (zeros after it ended:
        outputs nothing reads)."""
        steps, b, h, dev = trace.steps, len(self.episodes), self.config.hidden, self.device
        t_n = len(steps)
        acted = trace_active(steps)  # [T, B]
        picked = torch.from_numpy(np.flatnonzero(acted)).to(dev)
        views_r, cands_r = self.encode_replay(trace, acted)  # [R, 36, H], [R, K, H]
        cands = scatter_rows(cands_r, picked, t_n * b).view(t_n, b, -1, h)
        cands = self.with_travel(cands, stack_padded([s["distance"] for s in steps]))
        with_stop = torch.cat([cands.new_zeros(t_n, b, 1, h), cands], 2)
        chosen = with_stop[
            torch.arange(t_n, device=dev)[:, None],
            torch.arange(b, device=dev),
            torch.from_numpy(np.stack(trace.choices)).to(dev),
        ]
        mask = self.replay_mask("pool", cands[:, :, 0])
        hx, cx, prev, hs, pooled = self.summary, torch.zeros_like(self.summary), torch.zeros_like(self.summary), [], []
        # per-step slices by split / unbind: one backward node for all steps (``x[t]`` in the loop would each add
        # a zero-filled gradient of the whole [T, ...] tensor, quadratic in T). Each step attends over the views of
        # the episodes that acted only (their rows of ``views_r`` are contiguous, in episode order); an ended
        # episode's attended panorama is zero, as the attention over its zero views gave (nothing reads it).
        counts = acted.sum(1)
        views_t, chosen_t = views_r.split(counts.tolist()), chosen.unbind(0)
        mask_t = mask.unbind(0) if mask is not None else None
        for t in range(t_n):
            attended = self.attend_acting(views_t[t], hx, np.flatnonzero(acted[t]))
            attended = attended * mask_t[t] if mask_t is not None else attended
            hx, cx = self.cell(torch.cat([attended, prev], 1), (hx, cx))
            hs.append(hx)
            pooled.append(attended)
            prev = chosen_t[t]
        states = self.cross.over_steps(torch.stack(hs), self.ctx, self.ctx_mask).view(t_n * b, h)
        k = cands.shape[2]
        cand_mask = torch.from_numpy(stack_padded([s["cand_view"] >= 0 for s in steps], False)).to(dev)
        here = self.stop_candidate(torch.cat(pooled))
        # the real candidates only (an ended episode's rows and the padding are most of the [T, B, K] grid)
        cr, cc = torch.nonzero(cand_mask.view(t_n * b, k), as_tuple=True)
        entries = cands.view(t_n * b, k, h)[cr, cc]
        logits = self.scorer.entries(states, entries, cr, cc, k, here).view(t_n, b, k + 1)
        values = self.value_head(states).view(t_n, b)
        # AuxRN's trajectory input, each step's mean view [B, H] (zero for ended episodes, as before); views are
        # kept at the acting rows only (the localisation loss reads the stops')
        views_mean = [None] * t_n
        if getattr(self, "aux", None) is not None:
            views_mean = scatter_rows(views_r.mean(1), picked, t_n * b).view(t_n, b, h).unbind(0)
        extras = [
            {"cands": c, "h": h_t, "chosen": ch, "choice": choice, "angle4": s["angle4"], "views_mean": m}
            for c, h_t, ch, choice, s, m in zip(cands.unbind(0), hs, chosen_t, trace.choices, steps, views_mean)
        ]
        return logits, values, states.view(t_n, b, h), ActedRows(views_r, np.flatnonzero(acted), b), extras

    # --- Speaker-Follower's own parts ----------------------------------------------------
    def build_speaker(self) -> None:
        """The speaker of ``agent.speaker`` (not a submodule: it is not trained or saved with the follower)."""
        self.speaker: SpeakerScorer | None = None
        if self.config.speaker:
            self.speaker = load_speaker(
                self.config.speaker, self.vocab, self.feature_dim, self.angle_dim, torch.device("cpu")
            )
        elif self.config.pragmatic_candidates > 1:
            raise ConfigError("agent.pragmatic_candidates > 1 needs agent.speaker (a speaker run folder)")
        self.augmented: list[Episode] = []
        if self.config.augment:
            self.augmented = load_fao_episodes(self.config.augment)
            if not self.augmented:
                raise ConfigError(f"agent.augment: {self.config.augment} holds no episodes")

    def training_batch(self, episodes: list[Episode]) -> list[Episode]:
        """The batch with ``agent.augment_fraction`` of it drawn from the augmented items (torch's generator)."""
        if not self.augmented or self.config.augment_fraction <= 0:
            return episodes
        swap = torch.rand(len(episodes)) < self.config.augment_fraction
        picks = torch.randint(len(self.augmented), (len(episodes),)).tolist()
        return [self.augmented[k] if s else ep for ep, s, k in zip(episodes, swap.tolist(), picks)]

    @torch.no_grad()
    def run(self, env: SoonEnv, episodes: list[Episode]) -> list[Trajectory]:
        """Greedy routes; with ``agent.pragmatic_candidates=K`` the greedy route and K - 1 sampled ones, the one
        under which the speaker finds the instruction likeliest (per word) kept for each episode."""
        greedy = self.rollout(env, episodes, "greedy").trajectories
        k = self.config.pragmatic_candidates
        if k <= 1 or self.speaker is None:
            return greedy
        candidates = [greedy] + [self.rollout(env, episodes, "sample").trajectories for _ in range(k - 1)]
        return self.rescore(env, episodes, candidates)

    def rescore(self, env: SoonEnv, episodes: list[Episode], candidates: list[list[Trajectory]]) -> list[Trajectory]:
        """Per episode the candidate route with the highest speaker likelihood per word (the first on ties)."""
        assert self.speaker is not None
        self.speaker.model.to(self.device)
        scores = np.stack(
            [self.speaker.word_log_likelihood(env, episodes, c).cpu().numpy() for c in candidates]
        )  # [K, B]
        best = scores.argmax(0)
        return [candidates[best[b]][b] for b in range(len(episodes))]

    def imitation_rollouts(self, env: SoonEnv, episodes: list[Episode]) -> tuple[Rollout, ...]:
        """Teacher-forced and/or sampled rollouts supervised by the reference path (``agent.feedback``)."""
        fb = self.config.feedback
        if fb == "mixed":
            modes = ("teacher", "sample")
        else:
            modes = (fb,)
        return tuple(self.rollout(env, episodes, m, "reference") for m in modes)

    def rollout_loss(self, env: SoonEnv, episodes: list[Episode]) -> tuple[torch.Tensor, dict[str, float]]:
        episodes = self.training_batch(episodes)
        return self.losses(il=self.imitation_rollouts(env, episodes))


class PathTeacher:
    """A teacher that walks given paths: each agent's next viewpoint on its path, STOP at its end."""

    def __init__(self, paths: list[tuple[str, ...]]):
        self.paths = paths

    def __call__(self, env: SoonEnv) -> np.ndarray:
        walked = env.paths()
        out = np.full(len(self.paths), STOP, dtype=np.int64)
        for b, (path, done) in enumerate(zip(self.paths, walked)):
            if len(done) < len(path):
                out[b] = env.graph(b).index[path[len(done)]]
        return out


def last_steps(masks: list[np.ndarray]) -> np.ndarray:
    """Each agent's last active step ``[B]`` (-1: never active)."""
    return np.stack(masks).sum(0).astype(np.int64) - 1


class RCM(Follower):
    """RCM: imitation plus A2C on the extrinsic reward and the matching critic's intrinsic reward; SIL optional."""

    name = "rcm"
    defaults = {"il": 1.0, "rl": 1.0, "ge": 0.0, "loc": 1.0, "aux": 0.0, "stop": 1.0}
    #: Whether the agent has RCM's matching critic.
    has_critic = True

    def build(self, h: int) -> None:
        super().build(h)
        self.build_speaker()
        self.critic_model: SpeakerModel | None = None
        if self.has_critic and self.speaker is None:  # its own critic, learnt from the demonstrations
            c = self.config
            self.critic_model = SpeakerModel(
                len(self.vocab), self.feature_dim, self.feature_dim + self.angle_dim, c.embed, h, c.dropout
            )

    @property
    def critic(self) -> SpeakerScorer:
        """The matching critic: ``agent.speaker``'s speaker, else the agent's own."""
        if self.speaker is not None:
            self.speaker.model.to(self.device)
            return self.speaker
        assert self.critic_model is not None
        return SpeakerScorer(self.critic_model, self.vocab, self.config)

    @torch.no_grad()
    def intrinsic_reward(
        self, env: SoonEnv, episodes: list[Episode], trajectories: list[Trajectory], texts: list[str] | None = None
    ) -> np.ndarray:
        """``p(instruction | trajectory)`` per word ``[B]`` (the geometric mean of the word probabilities)."""
        was = self.critic.model.training
        self.critic.model.eval()
        try:
            return self.critic.word_log_likelihood(env, episodes, trajectories, texts).exp().cpu().numpy()
        finally:
            self.critic.model.train(was)

    def add_intrinsic(self, env: SoonEnv, episodes: list[Episode], rl: Rollout) -> np.ndarray:
        """Add ``agent.intrinsic_weight`` times the critic's reward at each episode's last step; returns it."""
        reward = self.intrinsic_reward(env, episodes, rl.trajectories)
        last = last_steps(rl.masks)
        for b in np.flatnonzero(last >= 0):
            rl.rewards[last[b]] = rl.rewards[last[b]].copy()
            rl.rewards[last[b]][b] += self.config.intrinsic_weight * reward[b]
        return reward

    def critic_loss(self, env: SoonEnv, episodes: list[Episode]) -> torch.Tensor | None:
        """The own critic's teacher-forced NLL per word on the reference paths (None with ``agent.speaker``)."""
        if self.critic_model is None or self.config.critic_weight <= 0:
            return None
        total, words = self.critic.likelihood(env, episodes)
        return -self.config.critic_weight * total.sum() / words.sum().clamp(min=1)

    def self_imitation(
        self, env: SoonEnv, episodes: list[Episode], rl: Rollout
    ) -> tuple[torch.Tensor | None, dict[str, float]]:
        """SIL: of the A2C rollout and ``agent.sil_samples - 1`` more samples, imitate per episode the one the
        critic scores highest."""
        candidates = [rl.trajectories]
        with torch.no_grad():
            candidates += [
                self.rollout(env, episodes, "sample").trajectories for _ in range(self.config.sil_samples - 1)
            ]
        scores = np.stack([self.intrinsic_reward(env, episodes, c) for c in candidates])
        best = scores.argmax(0)
        paths = [candidates[best[b]][b].path for b in range(len(episodes))]
        sil = self.rollout(env, episodes, "teacher", PathTeacher(paths))
        total, n = imitation_loss(sil.logits, sil.targets)
        logs = {"sil_score": float(scores.max(0).mean()), "sil_success": sil.success}
        return self.config.sil_weight * total / max(n, 1), logs

    def rollout_loss(self, env: SoonEnv, episodes: list[Episode]) -> tuple[torch.Tensor, dict[str, float]]:
        episodes = self.training_batch(episodes)
        il = self.rollout(env, episodes, "teacher", "reference")
        rl = self.rollout(env, episodes, "sample", None)
        extra: dict[str, torch.Tensor] = {}
        logs: dict[str, float] = {}
        if self.has_critic:
            if self.config.intrinsic_weight > 0:
                logs["intrinsic"] = float(self.add_intrinsic(env, episodes, rl).mean())
            if self.config.sil:
                term, sil_logs = self.self_imitation(env, episodes, rl)
                extra["sil"] = term
                logs.update(sil_logs)
            critic = self.critic_loss(env, episodes)
            if critic is not None:
                extra["critic"] = critic
        loss, out = self.losses(il=(il,), rl=rl, extra=extra)
        return loss, {**out, **logs}


class AuxRN(RCM):
    """AuxRN: the follower's imitation and A2C plus its four auxiliary tasks (``agents.auxiliary``)."""

    name = "auxrn"
    defaults = {"il": 1.0, "rl": 1.0, "ge": 0.0, "loc": 1.0, "aux": 1.0, "stop": 1.0}
    has_critic = False

    def build(self, h: int) -> None:
        super().build(h)
        self.aux = AuxiliaryTasks(len(self.vocab), self.config.embed, h, self.config.dropout)

    def rollout_loss(self, env: SoonEnv, episodes: list[Episode]) -> tuple[torch.Tensor, dict[str, float]]:
        episodes = self.training_batch(episodes)
        il = self.rollout(env, episodes, "teacher", "reference")
        tokens = torch.from_numpy(
            self.vocab.batch([instruction_text(ep, self.config.granularity) for ep in episodes], self.config.max_words)
        ).to(self.device)
        raw = self.aux(il, self.summary, tokens, [ep.item_id for ep in episodes])  # before the next reset
        w = self.weight("aux")
        rl = self.rollout(env, episodes, "sample", None)
        loss, logs = self.losses(il=(il,), rl=rl, extra={k: w * v for k, v in raw.items()})
        logs.update({k: float(v.detach()) for k, v in raw.items()})
        return loss, logs
