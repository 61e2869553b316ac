"""Gymnasium API over the batched :class:`~soonav.env.SoonEnv`: ``soonav/SOON-v0``.

``gymnasium.make("soonav/SOON-v0", benchmark="fao-synth", split="test", preset="tiny")`` is
:class:`SoonGymEnv`, one agent (a SoonEnv of batch size 1);
``gymnasium.make_vec("soonav/SOON-v0", num_envs=N, vectorization_mode="vector_entry_point", ...)``
is :class:`SoonVectorEnv`, N agents stepping together in one SoonEnv, with autoreset.

Observation (a ``Dict``; K = ``max_candidates``, D the view-feature size, A the angle channels,
L = ``max_words``, V the vocabulary size, N the most viewpoints of a scan of the split):

=================  =====================================  ==================================================
key                space                                  meaning
=================  =====================================  ==================================================
``cand_feature``   Box ``[K, D + A]`` float32             view feature of each candidate + angle encoding
``cand_node``      Box ``[K]`` int64 in ``[-1, N)``       candidate's node index in its scan graph (-1 pad)
``cand_view``      Box ``[K]`` int64 in ``[-1, 36)``      the view the candidate appears in (-1 pad)
``cand_heading``   Box ``[K]`` float32 in ``[-pi, pi]``   heading relative to the agent's (0 pad)
``cand_elevation`` Box ``[K]`` float32 in ``[-pi/2, pi/2]``
``cand_distance``  Box ``[K]`` float32 ``>= 0``           edge length in metres (0 pad; bound: longest edge)
``cand_mask``      MultiBinary ``K`` (int8)               1 where a candidate is real
``pano``           Box ``[36, D]`` float32                the panorama at the current viewpoint
``instruction``    MultiDiscrete ``[L]`` of V (int64)     token ids ending with EOS (2), padded with 0
``node``           Discrete N                             the current node index
``heading``        Box ``[1]`` float32 in ``[0, 2pi]``    the agent's absolute heading
``position``       Box ``[3]`` float32                    the viewpoint's position (GPS; bound: the scans')
``steps``          Discrete ``max_steps + 1``             decisions taken
=================  =====================================  ==================================================

View features are unbounded (``-inf, inf``: TSV/HDF5 features have no fixed range, and check_env
warns about it). Nothing in it depends on the target (rewards and ``info`` may). The vocabulary is built from the
benchmark's ``train`` split (:func:`soonav.agents.text.build_vocab`; the split itself when there is no
train split), or given (``vocab=``, e.g. a trained run's).

Action (a ``Dict``): ``choice`` Discrete ``K + 1``, 0 = STOP and ``k`` = candidate ``k - 1``;
``direction`` Box ``[2]`` in ``[0, 1]``, the object's normalised heading and elevation
(``h / 2pi``, ``(e + pi) / 2pi``, SPEC section 3) that the trajectory reports at STOP (the last
one given counts). A ``choice`` naming a padded candidate (``cand_mask`` 0) is **treated as STOP**
and reported as ``info["invalid_action"] = True`` (``invalid_action="raise"`` raises ValueError
instead); ``info["action_mask"]`` (int8 ``[K + 1]``) is the mask to sample valid choices with
(``action_space["choice"].sample(mask=info["action_mask"])``).

Episodes end by STOP (``terminated``) or after ``max_steps`` decisions (``truncated``); the reward is
SoonEnv's (:class:`~soonav.env.EnvConfig`). At the end ``info`` holds the ``trajectory``
(:class:`~soonav.evaluation.trajectory.Trajectory`, what :meth:`Benchmark.score` scores) and, where
the split has ground truth, its official ``metrics`` (``Benchmark.score`` of that one trajectory;
``score_episodes=False`` skips them, a quarter of a 64-agent vector env's time).
"""

from __future__ import annotations

import math
import os
from collections import deque
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

if TYPE_CHECKING:  # soonav's data and env stack (numba, scipy) load on first construction, not on import
    from soonav.agents.text import Vocab
    from soonav.data import Benchmark
    from soonav.datasets.episode import Episode
    from soonav.env import SoonEnv
    from soonav.env.env import Observation
    from soonav.evaluation.trajectory import Trajectory
    from soonav.features import ViewFeatures

ENV_ID = "soonav/SOON-v0"
STOP = -1  # soonav.env.STOP
NUM_VIEWS = 36
INVALID_ACTIONS = ("stop", "raise")
_VOCABS: dict[tuple[str, float, str], Vocab] = {}


def register_envs() -> None:
    """Register ``soonav/SOON-v0`` with Gymnasium (idempotent; entry points are strings, nothing heavy loads)."""
    from gymnasium.envs.registration import register, registry

    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point="soonav.gym_env:SoonGymEnv",
            vector_entry_point="soonav.gym_env:SoonVectorEnv",
        )


# --- shared set-up ----------------------------------------------------------------------------
class _Setup:
    """What both envs share: the benchmark, its episodes, vocabulary, padded sizes and spaces."""

    def __init__(
        self,
        benchmark: str | os.PathLike | Benchmark,
        split: str,
        preset: str,
        data_root: str | os.PathLike | None,
        seed: int,
        max_candidates: int | None,
        max_words: int,
        features: Any,
        granularity: str,
        vocab: Vocab | None,
        episodes: Sequence[Episode] | None,
        invalid_action: str,
        score_episodes: bool,
        env_options: dict[str, Any],
    ):
        from soonav.agents.text import build_vocab, instruction_text
        from soonav.config import FeatureConfig
        from soonav.data import Benchmark

        if invalid_action not in INVALID_ACTIONS:
            raise ValueError(f"invalid_action must be one of {INVALID_ACTIONS}, got {invalid_action!r}")
        if max_words < 1:
            raise ValueError(f"max_words must be at least 1, got {max_words}")
        self.bench = (
            benchmark
            if isinstance(benchmark, Benchmark)
            else Benchmark.open(benchmark, data_root=data_root, preset=preset, seed=seed)
        )
        self.split = split
        self.episodes = list(episodes) if episodes is not None else self.bench.episodes(split)
        if not self.episodes:
            raise ValueError(f"split '{split}' has no episodes")
        if features is None or isinstance(features, FeatureConfig):
            features = self.bench.features(features)
        elif isinstance(features, str):
            features = self.bench.features(FeatureConfig(kind=features))
        self.features: ViewFeatures = features
        self.soon_options = dict(env_options)
        self.scored = bool(score_episodes) and split in self.bench.split_files and self.bench.has_ground_truth(split)
        self.invalid_action = invalid_action
        self.granularity = granularity
        self._text = instruction_text
        if vocab is None:
            source = "train" if "train" in self.bench.split_files else split
            path = self.bench.split_file(source)
            key = (str(path.resolve()), path.stat().st_mtime, source)
            if key not in _VOCABS:
                _VOCABS[key] = build_vocab(self.bench.episodes(source))
            vocab = _VOCABS[key]
        self.vocab = vocab
        self.max_words = int(max_words)
        self._tokens: dict[int, np.ndarray] = {}

        graphs = [self.bench.graphs.get(s) for s in sorted({ep.scan for ep in self.episodes})]
        self.max_nodes = max(len(g) for g in graphs)
        most = max(int(np.diff(g.adjacency.indptr).max(initial=0)) for g in graphs)
        positions = np.concatenate([g.positions for g in graphs])
        self.low, self.high = positions.min(axis=0) - 1.0, positions.max(axis=0) + 1.0  # metres
        self.longest = max(float(g.adjacency.data.max(initial=0.0)) for g in graphs) + 1.0
        self.K = int(max_candidates) if max_candidates is not None else max(most, 1)
        if self.K < 1:
            raise ValueError(f"max_candidates must be at least 1, got {max_candidates}")

    def make_soon(self) -> SoonEnv:
        """A fresh batched SoonEnv over the benchmark's graphs."""
        env = self.bench.env(self.features, **self.soon_options)
        self.max_steps = env.config.max_steps
        self.D, self.A = int(self.features.dim), int(env.config.angle_dim)
        return env

    # spaces ----------------------------------------------------------------------------------
    def observation_space(self) -> spaces.Dict:
        k, d, a = self.K, self.D, self.A
        f32 = np.float32
        return spaces.Dict(
            {
                "cand_feature": spaces.Box(-np.inf, np.inf, (k, d + a), f32),
                "cand_node": spaces.Box(-1, self.max_nodes - 1, (k,), np.int64),
                "cand_view": spaces.Box(-1, NUM_VIEWS - 1, (k,), np.int64),
                "cand_heading": spaces.Box(-math.pi, math.pi, (k,), f32),
                "cand_elevation": spaces.Box(-math.pi / 2, math.pi / 2, (k,), f32),
                "cand_distance": spaces.Box(0.0, self.longest, (k,), f32),
                "cand_mask": spaces.MultiBinary(k),
                "pano": spaces.Box(-np.inf, np.inf, (NUM_VIEWS, d), f32),
                "instruction": spaces.MultiDiscrete(np.full(self.max_words, len(self.vocab), dtype=np.int64)),
                "node": spaces.Discrete(self.max_nodes),
                "heading": spaces.Box(0.0, 2 * math.pi, (1,), f32),
                "position": spaces.Box(self.low.astype(f32), self.high.astype(f32), (3,), f32),
                "steps": spaces.Discrete(self.max_steps + 1),
            }
        )

    def action_space(self) -> spaces.Dict:
        return spaces.Dict({"choice": spaces.Discrete(self.K + 1), "direction": spaces.Box(0.0, 1.0, (2,), np.float32)})

    # episodes and observations ---------------------------------------------------------------
    def tokens(self, index: int) -> np.ndarray:
        """The padded ``[L]`` token ids of an episode (cached)."""
        if index not in self._tokens:
            ids = self.vocab.encode(self._text(self.episodes[index], self.granularity), self.max_words)
            out = np.zeros(self.max_words, dtype=np.int64)
            out[: len(ids)] = ids
            self._tokens[index] = out
        return self._tokens[index]

    def episode_index(self, value: Any, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` episode indices: given (an int or ``n`` ints, checked) or drawn from ``rng``."""
        if value is None:
            return rng.integers(len(self.episodes), size=n)
        idx = np.asarray(value, dtype=np.int64).reshape(-1)
        if idx.size == 1 and n > 1:
            idx = np.repeat(idx, n)
        if idx.size != n or (idx < 0).any() or (idx >= len(self.episodes)).any():
            raise ValueError(f"episode_index must be {n} index(es) in [0, {len(self.episodes)}), got {value!r}")
        return idx

    def batch_obs(self, o: Observation, rows: np.ndarray, index: np.ndarray) -> dict[str, np.ndarray]:
        """Padded observations of agents ``rows`` (``[len(rows), ...]`` each; ``index`` their episodes)."""
        k, n = self.K, len(rows)
        got = min(k, o.cand_node.shape[1])

        def pad(x: np.ndarray, fill: float, dtype: Any) -> np.ndarray:
            out = np.full((n, k, *x.shape[2:]), fill, dtype=dtype)
            out[:, :got] = x[rows, :got]
            return out

        cand_node = pad(o.cand_node, -1, np.int64)
        mask = cand_node >= 0
        return {
            "cand_feature": pad(o.cand_feature, 0.0, np.float32),
            "cand_node": cand_node,
            "cand_view": pad(o.cand_view, -1, np.int64),
            "cand_heading": np.clip(pad(o.cand_heading, 0.0, np.float32), -math.pi, math.pi).astype(np.float32),
            "cand_elevation": np.clip(pad(o.cand_elevation, 0.0, np.float32), -math.pi / 2, math.pi / 2).astype(
                np.float32
            ),
            "cand_distance": pad(o.cand_distance, 0.0, np.float32),
            "cand_mask": mask.astype(np.int8),
            "pano": o.pano_table.panoramas(o.pano_rows[rows]),
            "instruction": np.stack([self.tokens(int(i)) for i in index]),
            "node": o.node[rows].astype(np.int64),
            "heading": np.mod(o.heading[rows], 2 * math.pi).astype(np.float32)[:, None],
            "position": o.position[rows].astype(np.float32),
            "steps": np.minimum(o.steps[rows], self.max_steps).astype(np.int64),
        }

    def node_actions(self, choice: np.ndarray, cand_node: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Graph actions of ``choice [B]`` given the observed ``cand_node [B, K]``; invalid choices -> STOP
        (or ValueError with ``invalid_action="raise"``). Returns (actions, invalid mask)."""
        choice = np.asarray(choice).astype(np.int64).reshape(-1)
        b = len(choice)
        out_of_range = (choice < 0) | (choice > self.K)
        if out_of_range.any():
            raise ValueError(f"choice must be in [0, {self.K}] (0 = STOP), got {choice[out_of_range][0]}")
        padded = np.full((b, self.K + 1), -1, dtype=np.int64)  # SoonEnv pads to the batch's most candidates
        got = min(self.K, cand_node.shape[1])
        padded[:, 1 : got + 1] = cand_node[:, :got]
        picked = np.where(choice > 0, padded[np.arange(b), choice], STOP)
        invalid = (choice > 0) & (picked < 0)
        if invalid.any() and self.invalid_action == "raise":
            i = int(np.flatnonzero(invalid)[0])
            raise ValueError(f"agent {i}: choice {int(choice[i])} names a padded candidate (cand_mask is 0)")
        return np.where(invalid, STOP, picked).astype(np.int64), invalid

    def action_mask(self, cand_mask: np.ndarray) -> np.ndarray:
        """``[..., K + 1]`` int8: STOP then the candidates."""
        return np.concatenate([np.ones((*cand_mask.shape[:-1], 1), np.int8), cand_mask.astype(np.int8)], axis=-1)

    def metrics(self, trajectory: Trajectory) -> dict[str, float] | None:
        """The official metrics of one trajectory (None when the split has no ground truth)."""
        return self.bench.score(self.split, [trajectory]) if self.scored else None


def _directions(direction: Any, b: int) -> np.ndarray:
    if direction is None:
        return np.tile(np.array([0.0, 0.5]), (b, 1))
    return np.asarray(direction, dtype=np.float64).reshape(b, 2)


# --- one agent ----------------------------------------------------------------------------------
class SoonGymEnv(gym.Env):
    """One SOON agent as a Gymnasium env (see the module docstring for spaces and rules).

    ``benchmark``: a name (``fao-synth``, ``fao-reverie``, ``r2r``), a benchmark folder or a
    :class:`~soonav.data.Benchmark`; ``preset``, ``seed`` and ``data_root`` open it (``seed`` is the
    generated benchmark's seed, not the episode draw: pass ``reset(seed=...)`` for that).
    ``features``: None (the benchmark's default), a feature kind, a FeatureConfig or a ViewFeatures.
    ``episodes`` replaces the split's episodes; ``vocab`` the train-split vocabulary.
    Any other keyword is an :class:`~soonav.env.EnvConfig` field (``max_steps``, ``reward``, ...).

    ``reset(options={"episode_index": i})`` plays episode ``i`` of the split; otherwise one is drawn
    with the env's ``np_random``.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        benchmark: str | os.PathLike | Benchmark = "fao-synth",
        split: str = "test",
        preset: str = "default",
        data_root: str | os.PathLike | None = None,
        seed: int = 0,
        max_candidates: int | None = None,
        max_words: int = 80,
        features: Any = None,
        granularity: str = "full",
        vocab: Vocab | None = None,
        episodes: Sequence[Episode] | None = None,
        invalid_action: str = "stop",
        score_episodes: bool = True,
        render_mode: str | None = None,
        **env_options: Any,
    ):
        if render_mode is not None:
            raise ValueError("soonav/SOON-v0 has no render modes")
        self.setup = _Setup(
            benchmark, split, preset, data_root, seed, max_candidates, max_words, features, granularity, vocab,
            episodes, invalid_action, score_episodes, env_options,
        )  # fmt: skip
        self.soon = self.setup.make_soon()
        self.observation_space = self.setup.observation_space()
        self.action_space = self.setup.action_space()
        self.render_mode = None
        self._obs: Observation | None = None
        self._index = 0
        self._done = True

    @property
    def benchmark(self) -> Benchmark:
        """The benchmark the episodes come from (its ``score`` gives the official metrics)."""
        return self.setup.bench

    @property
    def episodes(self) -> list[Episode]:
        """The episodes ``episode_index`` counts in."""
        return self.setup.episodes

    def _observation(self) -> dict[str, np.ndarray]:
        assert self._obs is not None
        batch = self.setup.batch_obs(self._obs, np.zeros(1, dtype=np.int64), np.array([self._index]))
        return {key: value[0] for key, value in batch.items()}

    def _info(self, obs: dict[str, np.ndarray]) -> dict[str, Any]:
        ep = self.setup.episodes[self._index]
        return {
            "episode_index": self._index,
            "episode_id": ep.episode_id,
            "action_mask": self.setup.action_mask(obs["cand_mask"]),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        self._index = int(self.setup.episode_index(options.get("episode_index"), self.np_random, 1)[0])
        self._obs = self.soon.reset([self.setup.episodes[self._index]])
        self._done = False
        obs = self._observation()
        return obs, self._info(obs)

    def step(self, action: dict[str, Any]):
        if self._obs is None or self._done:
            raise RuntimeError("the episode is over (or never began): call reset()")
        nodes, invalid = self.setup.node_actions(np.asarray(action["choice"]).reshape(1), self._obs.cand_node)
        self._obs, reward, terminated, truncated, extra = self.soon.step(nodes, _directions(action["direction"], 1))
        obs = self._observation()
        info = self._info(obs)
        info.update(
            invalid_action=bool(invalid[0]),
            distance=float(extra["distance"][0]),
            success=bool(self.soon.success()[0]),
        )
        term, trunc = bool(terminated[0]), bool(truncated[0])
        if term or trunc:
            self._done = True
            trajectory = self.soon.trajectories()[0]
            info["trajectory"] = trajectory
            metrics = self.setup.metrics(trajectory)
            if metrics is not None:
                info["metrics"] = metrics
        return obs, float(reward[0]), term, trunc, info

    def trajectory(self) -> Trajectory:
        """What the agent did so far in this episode."""
        return self.soon.trajectories()[0]


# --- N agents together ----------------------------------------------------------------------------
def reset_agents(env: SoonEnv, rows: np.ndarray, episodes: Sequence[Episode]) -> Observation:
    """Restart agents ``rows`` of a running SoonEnv on ``episodes`` (:meth:`SoonEnv.reset_agents`)."""
    return env.reset_agents(rows, episodes)


def _with_masks(info: dict[str, Any], n: int) -> dict[str, Any]:
    """Gymnasium vector infos: every key ``k`` without its ``_k`` mask gets an all-True one."""
    for key in [k for k in info if not k.startswith("_") and f"_{k}" not in info]:
        info[f"_{key}"] = np.ones(n, dtype=bool)
    return info


class SoonVectorEnv(VectorEnv):
    """``num_envs`` SOON agents in one batched SoonEnv behind Gymnasium's VectorEnv API.

        Same arguments as :class:`SoonGymEnv`, plus ``num_envs`` and ``autoreset_mode`` (``NextStep``,
        the Gymnasium 1.x default, ``SameStep`` or ``Disabled``; ``metadata["autoreset_mode"]`` says which):

        * NEXT_STEP: the step an agent ends returns its final observation with terminated/truncated set
          (and ``info["trajectory"]``); at the next ``step`` its action is ignored, it starts a new episode
          and returns that episode's first observation with reward 0 and terminated = truncated = False.
        * SAME_STEP: the ending step already returns the new episode's first observation; the final one
          is ``info["final_obs"]`` (an object array) and the final step's info ``info["final_info"]``.
        * DISABLED: agents are never restarted by ``step`` (a finished agent's actions are ignored, it
          earns 0 and stays terminated/truncated); ``reset(options={"reset_mask": mask})`` restarts some.

        New episodes are drawn with the vector env's ``np_random`` (``reset(seed=...)`` seeds it), or
        ``reset(options={"episode_index": [i0, ..., iN-1]})`` picks the first ones. Infos are Gymnasium
        vector infos (arrays with ``_key`` masks): ``episode_index``, ``action_mask``,
        ``invalid_action``, ``distance`` and ``success`` every step; ``trajectory`` and ``metrics`` where an
        episode ended. :attr:`finished` holds the trajectories of the last ``max_finished`` episodes that ended
    (a deque, oldest first; None keeps all), ready for :meth:`Benchmark.score`.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        benchmark: str | os.PathLike | Benchmark = "fao-synth",
        split: str = "test",
        preset: str = "default",
        data_root: str | os.PathLike | None = None,
        seed: int = 0,
        max_candidates: int | None = None,
        max_words: int = 80,
        features: Any = None,
        granularity: str = "full",
        vocab: Vocab | None = None,
        episodes: Sequence[Episode] | None = None,
        invalid_action: str = "stop",
        score_episodes: bool = True,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        max_finished: int | None = 100_000,
        render_mode: str | None = None,
        **env_options: Any,
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        if render_mode is not None:
            raise ValueError("soonav/SOON-v0 has no render modes")
        self.setup = _Setup(
            benchmark, split, preset, data_root, seed, max_candidates, max_words, features, granularity, vocab,
            episodes, invalid_action, score_episodes, env_options,
        )  # fmt: skip
        self.soon = self.setup.make_soon()
        self.num_envs = int(num_envs)
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = None
        self.single_observation_space = self.setup.observation_space()
        self.single_action_space = self.setup.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._obs: Observation | None = None
        self._index = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self.finished: deque[Trajectory] = deque(maxlen=max_finished)

    @property
    def benchmark(self) -> Benchmark:
        """The benchmark the episodes come from."""
        return self.setup.bench

    @property
    def episodes(self) -> list[Episode]:
        """The episodes ``episode_index`` counts in."""
        return self.setup.episodes

    def _observation(self) -> dict[str, np.ndarray]:
        assert self._obs is not None
        return self.setup.batch_obs(self._obs, np.arange(self.num_envs), self._index)

    def _restart(self, rows: np.ndarray, index: np.ndarray) -> None:
        self._index[rows] = index
        eps = [self.setup.episodes[int(i)] for i in index]
        if self._obs is None or len(rows) == self.num_envs:
            self._obs = self.soon.reset([self.setup.episodes[int(i)] for i in self._index])
        else:
            self._obs = reset_agents(self.soon, rows, eps)
        self._autoreset[rows] = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None or self._obs is None:
            rows = np.arange(self.num_envs)
        else:
            mask = np.asarray(mask, dtype=bool).reshape(self.num_envs)
            if not mask.any():
                raise ValueError("options['reset_mask'] must have at least one True value")
            rows = np.flatnonzero(mask)
        index = self.setup.episode_index(options.get("episode_index"), self.np_random, len(rows))
        self._restart(rows, index)
        obs = self._observation()
        info = {"episode_index": self._index.copy(), "action_mask": self.setup.action_mask(obs["cand_mask"])}
        return obs, _with_masks(info, self.num_envs)

    def step(self, actions: dict[str, Any]):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        n = self.num_envs
        restart = np.flatnonzero(self._autoreset) if self.autoreset_mode == AutoresetMode.NEXT_STEP else []
        choice = np.asarray(actions["choice"]).reshape(n).copy()
        if len(restart):
            choice[restart] = 0  # ignored: these agents are done in SoonEnv until restarted below
        nodes, invalid = self.setup.node_actions(choice, self._obs.cand_node)
        active = ~self.soon.done
        self._obs, reward, terminated, truncated, extra = self.soon.step(nodes, _directions(actions["direction"], n))
        ended = extra["ended"]
        if self.autoreset_mode != AutoresetMode.DISABLED:  # SoonEnv's flags stay set: DISABLED reports them so
            terminated, truncated = terminated & ended, truncated & ended
        info: dict[str, Any] = {
            "invalid_action": invalid & active,
            "distance": extra["distance"].astype(np.float64),
            "success": self.soon.success().copy(),
        }
        ends = np.flatnonzero(ended)
        if ends.size:
            trajectories = self.soon.trajectories()
            traj = np.full(n, None, dtype=object)
            scored = np.full(n, None, dtype=object)
            for i in ends.tolist():
                traj[i] = trajectories[i]
                scored[i] = self.setup.metrics(trajectories[i])
                self.finished.append(trajectories[i])
            info["trajectory"], info["_trajectory"] = traj, ended.copy()
            if self.setup.scored:
                info["metrics"], info["_metrics"] = scored, ended.copy()
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            if len(restart):
                self._restart(restart, self.setup.episode_index(None, self.np_random, len(restart)))
                reward[restart] = 0.0
                terminated[restart] = truncated[restart] = False
                info["distance"][restart] = self.soon.distance_to_target()[restart]
                info["success"][restart] = self.soon.success()[restart]
            self._autoreset = ended.copy()
            obs = self._observation()
        elif self.autoreset_mode == AutoresetMode.SAME_STEP and ends.size:
            final = self._observation()
            final_obs = np.full(n, None, dtype=object)
            final_info = _with_masks({key: value.copy() for key, value in info.items()}, n)
            for i in ends.tolist():
                final_obs[i] = {key: value[i] for key, value in final.items()}
            self._restart(ends, self.setup.episode_index(None, self.np_random, ends.size))
            info["final_obs"], info["_final_obs"] = final_obs, ended.copy()
            info["final_info"], info["_final_info"] = final_info, ended.copy()
            info["distance"][ends] = self.soon.distance_to_target()[ends]
            info["success"][ends] = self.soon.success()[ends]
            obs = self._observation()
        else:
            obs = self._observation()
        info["episode_index"] = self._index.copy()
        info["action_mask"] = self.setup.action_mask(obs["cand_mask"])
        return obs, reward.astype(np.float64), terminated, truncated, _with_masks(info, n)

    def trajectories(self) -> list[Trajectory]:
        """What each agent did so far in its current episode."""
        return self.soon.trajectories()


register_envs()

__all__ = ["ENV_ID", "SoonGymEnv", "SoonVectorEnv", "register_envs", "reset_agents"]
