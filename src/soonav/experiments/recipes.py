"""The paper's experiments as named recipes (configs in the package, not shell scripts)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

from soonav.config import GBE_ADDITIONS
from soonav.errors import SoonavError
from soonav.experiments import paper


@dataclass(frozen=True)
class Augmentation:
    """Speaker-Follower's first two stages, run before its row trains: a speaker (``--agent speaker``) at the
    row's budget, seed and overrides, then ``per_item`` speaker-described (object, start) pairs per train item
    (at most ``max_paths``) that the follower mixes into its batches (``agent.augment``).

    The SF paper augments R2R's 14k training instructions with 178k (about 12 per instruction).
    """

    per_item: int = 10
    max_paths: int = 20_000

    def paths(self, train_items: int) -> int:
        """How many augmented items a benchmark with ``train_items`` training items gets."""
        return max(1, min(self.per_item * train_items, self.max_paths))


@dataclass(frozen=True)
class Variant:
    """One row of a results table: an agent with config overrides. Overrides of
    :data:`soonav.config.EVALUATION_ONLY` train nothing: the row is the model of the row without them (its run,
    trained once for both), scored with them."""

    label: str
    agent: str
    overrides: tuple[str, ...] = ()
    paper: dict[str, tuple] = field(default_factory=dict, compare=False, hash=False)
    beyond_paper: bool = False  # a method past the paper's (``soonav demo`` leaves such rows out)
    augment: Augmentation | None = None  # trained on a speaker's augmented items (Speaker-Follower)


@dataclass(frozen=True)
class Recipe:
    """A results table: rows (variants), column groups (splits) and metrics per group."""

    name: str
    title: str
    variants: tuple[Variant, ...]
    splits: tuple[str, ...]
    metrics: tuple[str, ...]
    data: str | None = None  # forced benchmark (r2r); None: the --data given
    findings: tuple[tuple[str, str], ...] = ()  # (row, row) pairs the paper finds the first ahead of the second

    def paper_rows_only(self) -> Recipe:
        """This recipe without its rows beyond the paper (and their findings): what ``soonav demo`` trains."""
        return self._keeping(tuple(v for v in self.variants if not v.beyond_paper))

    def only_rows(self, labels: Sequence[str]) -> Recipe:
        """This recipe with the rows labelled ``labels`` only (in the recipe's order) and the findings between
        them; a label the recipe lacks is an error naming its rows."""
        known = [v.label for v in self.variants]
        if unknown := [label for label in labels if label not in known]:
            raise SoonavError(
                f"recipe '{self.name}' has no row {', '.join(map(repr, unknown))} (its rows: {', '.join(known)})"
            )
        return self._keeping(tuple(v for v in self.variants if v.label in labels))

    def _keeping(self, keep: tuple[Variant, ...]) -> Recipe:
        labels = {v.label for v in keep}
        findings = tuple(f for f in self.findings if f[0] in labels and f[1] in labels)
        return dataclasses.replace(self, variants=keep, findings=findings)


@dataclass(frozen=True)
class Budget:
    """How long each run trains (and on which generated preset when the data is fao-synth).

    Budgets train with Adam at 1e-3, for every agent alike: at the paper's RMSProp 1e-4
    (the trainer's default) runs this short learn next to nothing.
    """

    name: str
    synth_preset: str
    iterations: int
    batch_size: int
    eval_every: int
    eval_max_episodes: int
    minutes: float  # what the whole table3 recipe takes on 2 cores, told up front
    #: Speaker-Follower's speaker stage (None: ``iterations``). A speaker trained as long as its follower is
    #: weakly grounded at ``short``: on fao-synth's val_unseen_house (3 seeds) its per-word NLL of the true
    #: descriptions is 1.11-1.21 at 300 iterations against 0.93-0.94 at 900 (other items' 1.25-1.45 and
    #: 1.42-1.56), and it writes 260-624 distinct descriptions for 4,000 paths against 771-1,006.
    speaker_iterations: int | None = None
    #: The speaker stage's batch (None: ``batch_size``).
    speaker_batch_size: int | None = None
    #: ``train.lr_schedule``. GBE on fao-reverie, 3,000 iterations, 2 seeds (``results/long-training-gbe-fao-reverie``):
    #: with cosine decay SR on val_unseen_house at 3,000 is above 1,000 by +4.5 and +4.3 (both separated) and the
    #: last model is the best scored; at a constant 1e-3 it dips at 2,000 (-2.5 against 1,000, separated).
    lr_schedule: str = "constant"

    def overrides(self, speaker: bool = False) -> tuple[str, ...]:
        """Trainer overrides for this budget (``speaker``: for the speaker stage, its own iterations and batch)."""
        iterations = self.speaker_iterations if speaker and self.speaker_iterations else self.iterations
        batch = self.speaker_batch_size if speaker and self.speaker_batch_size else self.batch_size
        return (
            "train.optimizer=adam",
            "train.lr=1e-3",
            f"train.iterations={iterations}",
            f"train.batch_size={batch}",
            f"train.eval_every={self.eval_every}",
            f"train.eval_max_episodes={self.eval_max_episodes}",
            f"train.checkpoint_every={self.eval_every}",
            *((f"train.lr_schedule={self.lr_schedule}",) if self.lr_schedule != "constant" else ()),
        )


BUDGETS = {
    "tiny": Budget("tiny", "tiny", iterations=4, batch_size=4, eval_every=2, eval_max_episodes=8, minutes=1.5),
    # short: 300 x 48 episodes (issue 15: 3x the 300 x 16 of every `short` report made before 2026-12-24), the
    # speaker stage 900 x 16. The demo (table3's paper rows and the speaker stage, two runs at a time, the houses
    # cached) took 7.4 min on 2 idle cores (the speaker 0m58s, GBE 2m41s, GBE w/o GE 2m22s, RCM 2m49s, AuxRN 2m20s,
    # Speaker-Follower 2m15s; evaluations under 30 s of a run) and 8.4 an hour later (the same table to the last
    # digit), 9.6 min with the parent commit's code half an hour before, in a slower phase of the same machine (its
    # speed swings up to 2x); at 300 x 16 it took 8.3. Batches of 48 at the same 300 updates: a step costs about
    # 2x, not 3x, a batch-16 one (batch 64 trains about 2x the episodes/s of batch 16; at equal episodes 64 scored as
    # 16 did, results/batch-size-fao-reverie).
    "short": Budget(
        "short",
        "default",
        iterations=300,
        batch_size=48,
        eval_every=150,
        eval_max_episodes=120,
        minutes=10,
        speaker_iterations=900,
        speaker_batch_size=16,
    ),
    # long: 3,000 x 16 = 48k episodes, 12 epochs of fao-synth's 4,000 training episodes, at the constant rate: the
    # fao-synth budget for the final tables. At `short` the baselines are still climbing: val_unseen_house SR / SPL,
    # all 1,520 episodes, seed 0, table3's configs trained on (results/long-training-fao-synth): RCM 12.0 / 8.6 at
    # 300, 34.3 / 26.4 at 1,500, 43.8 / 32.7 at 3,000; AuxRN 23.4 / 17.9 at 300, level at 37-44 / 29-33 from 1,350
    # to 3,000; Speaker-Follower 12.6 / 8.9 at 300, 35.1 / 27.2 at 2,550; GBE level from 300 (43.0 / 24.2; 47.2 / 27.0
    # at 2,400); every agent level by 3,000 and none climbing after it (RCM 35-44 from 2,400 to 4,500, SF 27-36 to
    # 4,500). Evaluations every 250 on 300 episodes per split (selection on val_unseen_house), the final one on every
    # episode.
    "long": Budget(
        "long", "default", 3000, 16, eval_every=250, eval_max_episodes=300, minutes=420, speaker_iterations=900
    ),
    # full: 1,625 x 64 = 104k episodes, one epoch of fao-reverie's train split, the learning rate decayed (cosine)
    # to 0. Batches of 64: GBE trains about 2x the episodes/s of batches of 16 on fao-reverie (fresh models, one
    # thread: 18.7-20.7 against 8.4-10.8; the graph transformer 7.8-8.1 against 3.7-4.8). At equal episodes (48k,
    # cosine, 2 seeds; all 3,550 val_unseen_house episodes, results/batch-size-fao-reverie) the runs' selected
    # models score as the batch-16 runs' did (SR / SPL 17.4 / 9.4 and 15.3 / 7.5 against 15.8 / 8.7 and 16.1 / 7.9);
    # their last ones are 2.6 SR lower (15.4 and 13.6 against 17.0 and 17.2, inside each other's intervals). The
    # rate stays the default Adam 1e-3: 2e-3 at 64 (seed 0) ended below it, SPL -1.4 [-2.4, -0.4] (separated), SR
    # -1.5 [-3.4, +0.5]. ``minutes``: the 600 told for 6,500 x 16, halved by that 2x. Evaluations during training
    # score 1,000 episodes spread over each validation split (fao-reverie's have 10 starts an item: 17,750 episodes in
    # val_unseen_house; every one of them at 13 evaluations would be about 2 h of the run); the final evaluation
    # scores every episode. Timed end to end (results/full-budget-gbe-fao-reverie): GBE one epoch 79 min at a94421d's
    # speed, 65 min at b102177's (peak RSS 3.4 and 2.3 GB), the other core training.
    "full": Budget(
        "full",
        "default",
        iterations=1625,
        batch_size=64,
        eval_every=125,
        eval_max_episodes=1000,
        minutes=300,
        lr_schedule="cosine",
    ),
}

T3 = paper.TABLE3
#: Speaker-Follower in every table: the follower trained on the original items plus the speaker's. Its
#: pragmatic inference (``agent.pragmatic_candidates``) is the SF paper's beam-search setting, which walks
#: several routes before choosing one, so no single-run table uses it.
SF_AUGMENTATION = Augmentation()
TABLE3 = Recipe(
    name="table3",
    title="Table 3: baselines and GBE (OSR / SR / SPL / SFPL, %)",
    variants=(
        Variant("Random", "random", paper=T3["random"]),
        Variant("Explorer (name only, hand-written floor)", "explorer"),
        Variant("Speaker-Follower", "speaker_follower", paper=T3["speaker_follower"], augment=SF_AUGMENTATION),
        Variant("RCM", "rcm", paper=T3["rcm"]),
        Variant("AuxRN", "auxrn", paper=T3["auxrn"]),
        Variant("GBE w/o GE", "gbe_no_ge", paper=T3["gbe_no_ge"]),
        Variant("GBE", "gbe", paper=T3["gbe"]),
        Variant("Graph transformer (beyond the paper)", "graph_transformer", beyond_paper=True),
    ),
    splits=("val_seen_instrs", "val_seen_house", "val_unseen_house", "test"),
    metrics=("OSR", "SR", "SPL", "SFPL"),
    findings=(
        ("GBE", "Random"),
        ("GBE", "Speaker-Follower"),
        ("GBE", "RCM"),
        ("GBE", "AuxRN"),
        ("GBE", "GBE w/o GE"),
        ("GBE", "Explorer (name only, hand-written floor)"),
        ("Graph transformer (beyond the paper)", "GBE"),
    ),
)

MODALITIES = Recipe(
    name="modalities",
    title="Table 4: GBE with vision and language each on or off (SR / SPL / SFPL, %)",
    variants=tuple(
        Variant(
            f"vision {'on' if v else 'off'}, language {'on' if lang else 'off'}",
            "gbe",
            (f"agent.use_vision={str(v).lower()}", f"agent.use_language={str(lang).lower()}"),
            paper={"test": paper.MODALITIES[(v, lang)]},
        )
        for v, lang in ((False, False), (True, False), (False, True), (True, True))
    ),
    splits=("val_unseen_house", "test"),
    metrics=("SR", "SPL", "SFPL"),
    findings=(
        ("vision on, language on", "vision on, language off"),
        ("vision on, language on", "vision off, language on"),
        ("vision on, language on", "vision off, language off"),
    ),
)

GRANULARITY = Recipe(
    name="granularity",
    title="Table 5: GBE by instruction granularity (SR / SPL / SFPL, %)",
    variants=tuple(
        Variant(label, "gbe", (f"agent.granularity={g}",), paper={"test": paper.GRANULARITY[g]})
        for label, g in (
            ("(1) object name", "name"),
            ("(1)+(2) + attributes, relations", "name_attr_rel"),
            ("(1)+(2)+(3) + region", "region"),
            ("(4) full description", "full"),
        )
    ),
    splits=("val_unseen_house", "test"),
    metrics=("SR", "SPL", "SFPL"),
    findings=(("(4) full description", "(1) object name"),),
)

R2R = Recipe(
    name="r2r",
    title="Table 6 layout on R2R: NE (m) / OSR / SR / SPL (%)",
    variants=(
        Variant(
            "Speaker-Follower",
            "speaker_follower",
            paper={"val_unseen": paper.R2R["Speaker-Follower"]},
            augment=SF_AUGMENTATION,
        ),
        Variant("RCM", "rcm", paper={"val_unseen": paper.R2R["RCM"]}),
        Variant("GBE", "gbe", paper={"val_unseen": paper.R2R["GBE"]}),
    ),
    splits=("val_seen", "val_unseen"),
    metrics=("NE", "OSR", "SR", "SPL"),
    data="r2r",
    findings=(("GBE", "Speaker-Follower"), ("GBE", "RCM")),
)

GBE_ABLATION = Recipe(
    name="gbe-ablation",
    title="GBE as the paper writes it, each of our additions alone on it, and ours with all (SR / SPL / SFPL, %)",
    variants=(
        Variant("GBE (paper)", "gbe_paper", paper=T3["gbe"]),
        *(Variant(f"paper + {a}", "gbe_paper", (f"agent.additions={a}",)) for a in GBE_ADDITIONS),
        Variant("GBE (ours: all six)", "gbe"),
    ),
    splits=("val_unseen_house", "test"),
    metrics=("SR", "SPL", "SFPL"),
    findings=(
        *((f"paper + {a}", "GBE (paper)") for a in GBE_ADDITIONS),
        ("GBE (ours: all six)", "GBE (paper)"),
    ),
)

SPEAKER_FOLLOWER = Recipe(
    name="speaker-follower",
    title="Speaker-Follower with and without the speaker's augmented items (the SF paper's finding; SR / SPL / SFPL, %)",
    variants=(
        Variant("Follower (no augmentation)", "speaker_follower"),
        Variant("Speaker-Follower", "speaker_follower", paper=T3["speaker_follower"], augment=SF_AUGMENTATION),
    ),
    splits=("val_unseen_house", "test"),
    metrics=("SR", "SPL", "SFPL"),
    findings=(("Speaker-Follower", "Follower (no augmentation)"),),
)

GE_TEACHER = Recipe(
    name="ge-teacher",
    title="Why GBE's graph exploration (GE) does not help here: GE labels from the paper's nearest frontier or the"
    " shortest route, and no GE (SR / SPL / SFPL / TL)",
    variants=(
        Variant("GBE w/o GE", "gbe_no_ge"),
        Variant("GBE (GE: nearest frontier, the paper's)", "gbe"),
        Variant("GBE (GE: shortest route)", "gbe", ("agent.ge_teacher=shortest_route",)),
    ),
    splits=("val_unseen_house", "test"),
    metrics=("SR", "SPL", "SFPL", "TL"),
    findings=(
        ("GBE (GE: nearest frontier, the paper's)", "GBE w/o GE"),
        ("GBE (GE: shortest route)", "GBE w/o GE"),
        ("GBE (GE: shortest route)", "GBE (GE: nearest frontier, the paper's)"),
    ),
)

GRAPH_TRANSFORMER_ABLATION = Recipe(
    name="graph-transformer-ablation",
    title="Graph transformer (beyond the paper) beside GBE, without its global branch, without the pretrained language,"
    " without DUET's return to the best STOP (SR / SPL / SFPL, %)",
    variants=(
        Variant("GBE", "gbe"),
        Variant("Graph transformer", "graph_transformer", beyond_paper=True),
        Variant("w/o global branch", "graph_transformer", ("agent.global_branch=false",), beyond_paper=True),
        Variant(
            "w/o pretrained language", "graph_transformer", ("agent.pretrained_language=false",), beyond_paper=True
        ),
        # an evaluation-only option: the graph transformer's trained model scored without the return (no run of its own;
        # trained apart, its runs trained exactly as the graph transformer's, every loss the same, 3 seeds)
        Variant(
            "w/o return to the best STOP", "graph_transformer", ("agent.return_to_best_stop=false",), beyond_paper=True
        ),
    ),
    splits=("val_unseen_house", "test"),
    metrics=("SR", "SPL", "SFPL"),
    findings=(
        ("Graph transformer", "GBE"),
        ("Graph transformer", "w/o global branch"),
        ("Graph transformer", "w/o pretrained language"),
        ("Graph transformer", "w/o return to the best STOP"),
    ),
)

#: STOP's calibration in new houses: each agent's selected model scored again with ``agent.greedy_stop_offset`` (an
#: evaluation-only offset on the STOP logit; no run of its own). Each agent's offset was chosen on val_unseen_house
#: alone, by SPL, on seed 0's selected model of the 24k-episode fao-synth runs (grid 0, -1, -2, -3, and -4 for the graph
#: transformer; ``results/stop-calibration-fao-synth-24k``): GBE -1 (SPL 23.2, 25.0, 24.3, 19.6), the graph
#: transformer -2 (32.6, 34.1, 34.8, 32.2, 27.8). Test steered nothing. The offsets are of that setting: at ``short``
#: (300 x 16) the graph transformer's seed 0 loses SPL with -2 (-7.7); another budget or dataset wants its own choice
#: on its val_unseen_house (``benchmarks/checkpoints.py CKPT@agent.greedy_stop_offset=X``).
STOP_CALIBRATION = Recipe(
    name="stop-calibration",
    title="STOP calibrated on val_unseen_house (an offset on the STOP logit of greedy decisions, each agent its own):"
    " GBE and the graph transformer with and without it (SR / SPL / SFPL, %)",
    variants=(
        Variant("GBE", "gbe"),
        Variant("GBE, STOP offset -1", "gbe", ("agent.greedy_stop_offset=-1",)),
        Variant("Graph transformer", "graph_transformer", beyond_paper=True),
        Variant(
            "Graph transformer, STOP offset -2",
            "graph_transformer",
            ("agent.greedy_stop_offset=-2",),
            beyond_paper=True,
        ),
    ),
    splits=("val_unseen_house", "test"),
    metrics=("SR", "SPL", "SFPL"),
    findings=(
        ("GBE, STOP offset -1", "GBE"),
        ("Graph transformer, STOP offset -2", "Graph transformer"),
        ("Graph transformer", "GBE"),
        ("Graph transformer, STOP offset -2", "GBE, STOP offset -1"),
    ),
)

RECIPES = {
    r.name: r
    for r in (
        TABLE3,
        MODALITIES,
        GRANULARITY,
        R2R,
        GBE_ABLATION,
        SPEAKER_FOLLOWER,
        GE_TEACHER,
        GRAPH_TRANSFORMER_ABLATION,
        STOP_CALIBRATION,
    )
}


def get_recipe(name: str) -> Recipe:
    """A recipe by name (clear error otherwise)."""
    if name not in RECIPES:
        raise SoonavError(f"unknown recipe '{name}' (choose from {', '.join(RECIPES)})")
    return RECIPES[name]


def get_budget(name: str) -> Budget:
    """A training budget by name."""
    if name not in BUDGETS:
        raise SoonavError(f"unknown budget '{name}' (choose from {', '.join(BUDGETS)})")
    return BUDGETS[name]
