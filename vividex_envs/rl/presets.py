"""Training presets for the ViViDex state policies (PPO, stable-baselines3).

Two presets:

* ``"upstream"``: the hyperparameters of the ViViDex code (spec section 4), with the upstream action
  interface (absolute joint targets) and the upstream simulator settings. Meant for a many-core
  machine and 6e7..3e8 env steps, as upstream.
* ``"fast"``: our preset for a 2-core laptop: residual actions around the reference, a 2x cheaper
  simulator step and larger, fewer, more reused batches, so a policy improves within ~1e6 steps.

A preset holds everything ``train()`` needs besides the data (trajectory, object, data_dir), so a
run's ``config.json`` (which stores the preset as a dict) is enough to reproduce or resume it.

Example::

    from vividex_envs.rl.presets import get_preset
    p = get_preset("fast", n_envs=8)       # a copy with overrides
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Preset", "PRESETS", "get_preset", "preset_from_dict"]


@dataclass(frozen=True)
class Preset:
    """Environment and PPO settings of one training recipe. Field defaults are upstream's."""

    name: str
    description: str = ""

    # --- environment (keyword arguments of make_sb3_vec_env / gym.make, minus data and mode) ---
    #: "absolute" (upstream: action i maps onto actuator i's control range) or "residual".
    action_mode: str = "absolute"
    #: Residual bounds as fractions of each half range (action_mode="residual"): root and wrist,
    #: fingers; None = the env defaults (0.1 and 0.75).
    residual_scale: float | None = None
    residual_finger_scale: float | None = None
    #: rad of extra finger flexion on the reference during manipulation (env `grasp_squeeze`).
    grasp_squeeze: float = 0.0
    #: Where the hand starts (env `hand_init`): "zero" (upstream) or "reference".
    hand_init: str = "zero"
    #: Simulator overrides (None = upstream: timestep 0.0025 s, 10 substeps, 40 Hz control).
    sim: dict[str, Any] | None = None
    #: Reward overrides (None = upstream reward, see RelocateEnv's docstring).
    reward: dict[str, Any] | None = None
    #: Frames over which the reference tail slows to rest at the goal (env `tail_ease_steps`; 0 = upstream).
    tail_ease_steps: int = 0
    #: Parallel training envs (all stepped together in Rust) and the rayon threads stepping them
    #: (0 = one per core).
    n_envs: int = 32
    num_threads: int = 0
    #: torch intra-op threads during training. 1: torch's OpenMP threads and the Rust rayon threads
    #: otherwise fight over the cores (measured on 2 cores, 16 envs: predict 29 ms and a 512-sample
    #: gradient step 335 ms with 2 torch threads, 0.9 ms and 7 ms with 1); the MLPs are too small
    #: to gain from more.
    torch_threads: int = 1

    # --- PPO ---
    n_steps: int = 128  # per env and rollout
    batch_size: int = 256  # minibatch
    n_epochs: int = 5
    learning_rate: float = 1e-5
    #: "constant" or "linear" (linear decay from learning_rate to learning_rate * lr_final_fraction).
    lr_schedule: str = "constant"
    lr_final_fraction: float = 0.0
    gamma: float = 0.95
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    #: SB3 early stop of the epochs when the approximate KL exceeds 1.5 x target_kl (None: off).
    target_kl: float | None = None
    ent_coef: float = 0.001
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5  # SB3 default, upstream does not change it
    #: Hidden layers of the separate policy and value MLPs.
    net_arch_pi: tuple[int, ...] = (256, 128)
    net_arch_vf: tuple[int, ...] = (256, 128)
    activation: str = "tanh"  # "tanh" or "relu"
    ortho_init: bool = True
    log_std_init: float = -1.6
    adam_eps: float = 1e-5
    #: Normalise observations inside the policy (rl/normalize.py) with statistics measured from
    #: ``normalization_steps`` vector steps of the initial policy; upstream feeds them raw.
    normalize_observations: bool = False
    normalization_steps: int = 256
    #: Initial action mean: "qpos0" (upstream warm start: action-net bias = normalised action of
    #: qpos = 0, +0.2 on index 1 and 6..29, clipped to +-1; for absolute actions) or "zero"
    #: (action-net weights and bias zero: mean action 0 everywhere; for residual actions this
    #: replays the reference).
    action_init: str = "qpos0"
    #: Ours (docs/results.md, "Session 27"): for the first policy_warmup_steps env steps only the
    #: value net trains (the policy net and log-std are frozen), so that PPO's first policy updates
    #: use advantages of a fitted critic rather than of a random one. 0 = off (upstream).
    policy_warmup_steps: int = 0

    # --- curriculum (augmentation stage 0 -> 1 -> 2) ---
    #: Every curriculum_every env steps, curriculum_episodes stochastic episodes in train mode at the
    #: current stage; stage += 1 (max 2) if their mean pre-grasp success > curriculum_threshold.
    curriculum_every: int = 1_000_000
    curriculum_episodes: int = 25
    curriculum_threshold: float = 0.95

    # --- bookkeeping (not upstream facts: our defaults) ---
    #: Deterministic evaluation (test mode, stage 2) every eval_every env steps, eval_episodes episodes.
    eval_every: int = 1_000_000
    eval_episodes: int = 25
    #: Checkpoint (checkpoints/ppo_<steps>.zip and last.zip) every checkpoint_every env steps.
    checkpoint_every: int = 5_000_000

    extra: dict[str, Any] = field(default_factory=dict)

    def env_kwargs(self) -> dict[str, Any]:
        """The env keyword arguments this preset sets (gym.make / make_sb3_vec_env)."""
        return {
            "action_mode": self.action_mode,
            "residual_scale": self.residual_scale,
            "residual_finger_scale": self.residual_finger_scale,
            "grasp_squeeze": self.grasp_squeeze,
            "hand_init": self.hand_init,
            "sim": None if self.sim is None else dict(self.sim),
            "reward": None if self.reward is None else dict(self.reward),
            # Only when set, so that configs of runs before this option stay valid as they are.
            **({"tail_ease_steps": self.tail_ease_steps} if self.tail_ease_steps else {}),
        }

    @property
    def rollout_size(self) -> int:
        """Env steps per PPO rollout (n_envs * n_steps)."""
        return self.n_envs * self.n_steps

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["net_arch_pi"] = list(self.net_arch_pi)
        d["net_arch_vf"] = list(self.net_arch_vf)
        return d

    def validate(self) -> None:
        """Raise ValueError naming the first inconsistent field."""
        if self.action_mode not in ("absolute", "residual"):
            raise ValueError(f"preset {self.name!r}: action_mode must be 'absolute' or 'residual', got {self.action_mode!r}")
        if self.normalization_steps <= 0:
            raise ValueError(f"preset {self.name!r}: normalization_steps must be positive, got {self.normalization_steps}")
        if self.hand_init not in ("zero", "reference"):
            raise ValueError(f"preset {self.name!r}: hand_init must be 'zero' or 'reference', got {self.hand_init!r}")
        if self.action_init not in ("qpos0", "zero"):
            raise ValueError(f"preset {self.name!r}: action_init must be 'qpos0' or 'zero', got {self.action_init!r}")
        if self.lr_schedule not in ("constant", "linear"):
            raise ValueError(f"preset {self.name!r}: lr_schedule must be 'constant' or 'linear', got {self.lr_schedule!r}")
        if self.activation not in ("tanh", "relu"):
            raise ValueError(f"preset {self.name!r}: activation must be 'tanh' or 'relu', got {self.activation!r}")
        for k in ("n_envs", "n_steps", "batch_size", "n_epochs", "curriculum_every", "curriculum_episodes",
                  "eval_every", "checkpoint_every"):
            if int(getattr(self, k)) <= 0:
                raise ValueError(f"preset {self.name!r}: {k} must be positive, got {getattr(self, k)!r}")
        if self.policy_warmup_steps < 0:
            raise ValueError(f"preset {self.name!r}: policy_warmup_steps must be >= 0, got {self.policy_warmup_steps!r}")
        if self.eval_episodes < 0:
            raise ValueError(f"preset {self.name!r}: eval_episodes must be >= 0, got {self.eval_episodes!r}")
        if self.rollout_size % self.batch_size:
            # SB3 only warns; a truncated last minibatch silently changes the update.
            raise ValueError(
                f"preset {self.name!r}: n_envs * n_steps = {self.rollout_size} is not a multiple of "
                f"batch_size = {self.batch_size}"
            )


UPSTREAM = Preset(
    name="upstream",
    description="ViViDex upstream PPO (spec section 4): absolute actions, upstream simulator, 32 x 128 rollouts.",
    # Upstream action interface: absolute joint targets over the control ranges.
    action_mode="absolute",
    residual_scale=None,
    sim=None,  # upstream physics: dt 0.0025 s x 10 substeps
    reward=None,
    n_envs=32,  # 32 envs x n_steps 128 = 4096 steps per rollout
    num_threads=0,
    n_steps=128,
    batch_size=256,
    n_epochs=5,
    learning_rate=1e-5,  # constant
    lr_schedule="constant",
    gamma=0.95,
    gae_lambda=0.95,
    clip_range=0.2,
    ent_coef=0.001,
    vf_coef=0.5,
    net_arch_pi=(256, 128),
    net_arch_vf=(256, 128),
    activation="tanh",
    ortho_init=True,
    log_std_init=-1.6,
    adam_eps=1e-5,
    action_init="qpos0",  # warm start at the initial hand pose
    curriculum_every=1_000_000,
    curriculum_episodes=25,
    curriculum_threshold=0.95,
    eval_every=1_000_000,
    eval_episodes=25,
    checkpoint_every=5_000_000,
)

FAST = Preset(
    name="fast",
    description=(
        "2-core laptop preset: residual actions around the reference, dt 0.005 x 5 substeps, "
        "16 x 64 rollouts, lr 3e-4, 10 epochs."
    ),
    # Residual actions: the policy only learns a correction to the reference's joint targets, bounded
    # by 30% of each half range for root and wrist (+-7.5 / 6 / 12 cm on the slides: the open-loop
    # replay misses the pre-grasp pose by 9-10 cm because the kp 175 root servo lags the reference,
    # so the policy must be able to lead it) and 75% for the fingers, which must be free to squeeze
    # past the retargeted grasp (the scripted grasp check squeezes 1 rad). With a zero mean action the episode
    # starts as a replay of the reference, so exploration starts near a grasp instead of at qpos = 0;
    # this is what makes learning feasible within ~1e6 steps instead of upstream's 6e7+.
    action_mode="residual",
    residual_scale=0.3,
    residual_finger_scale=0.75,
    # The reference's own finger targets squeeze too little to lift (docs/physics.md: ~8 N in all);
    # a first 0.8M-step run without this learned the pre-grasp but stayed in contact on the table
    # (contact reward) instead of lifting. +1 rad on *J2 / THJ3 / -THJ0 is the scripted grasp's squeeze.
    grasp_squeeze=1.0,
    # Same 25 ms control step as upstream with half the substeps: ~2x faster stepping (16 envs on
    # 2 cores: ~1100 vs ~540 steps/s). Grasps still hold: vividex_envs.grasp_check on the tomato soup
    # can lifts 10.2 cm with 1.5 mm slip and 0.95 mm penetration (default sim: 10.0 cm, 1.6 mm, 0.96 mm).
    sim={"timestep": 0.005, "substeps": 5},
    # Ours (docs/results.md, session 2): start the hand at the pre-grasp window's first frame, and
    # apply the fingertip term of the manipulation reward whatever the object error (the paper's
    # Eq. 3; upstream's code gates it to 1 cm): run D, the first run that lifts and carries.
    hand_init="reference",
    reward={"gate_hand_term": False},
    # Ours (docs/results.md, session 4): the reference tail slows to rest at the goal over 8 frames
    # instead of stopping dead at 0.8 m/s. Run D's policy came within 3 cm of the goal in 64 % of
    # the episodes and stayed there in 8 %; fine-tuned on the eased tail, 0.43 (SR3 over 100 episodes).
    tail_ease_steps=8,
    # 16 envs fit 2 cores well (the Rust batch steps them on 2 rayon threads; more envs just lengthen
    # each vec step).
    n_envs=16,
    num_threads=2,
    n_steps=128,
    # 4 minibatches x up to 10 epochs per 2048-step rollout: more sample reuse than upstream (5 epochs
    # of 256) since env steps, not gradient steps, are the scarce resource here; target_kl stops the
    # epochs early (a first run at lr 3e-4 without it reached approx_kl 0.16, clip fraction 0.53).
    batch_size=512,
    n_epochs=10,
    target_kl=0.03,
    # 2e-4 (near the SB3/Adam default 3e-4) instead of 1e-5: upstream's rate is tuned for 3e8 steps; ours must
    # move in 1e6. Constant by default so that resuming to a larger --steps keeps the same rate;
    # set lr_schedule="linear" for a decay to 0 over the run.
    learning_rate=2e-4,
    lr_schedule="constant",
    # Same discounting as upstream: 60-step episodes, gamma 0.95 -> ~20-step horizon.
    gamma=0.95,
    gae_lambda=0.95,
    clip_range=0.2,
    # No entropy bonus: the std is learned from log_std_init; with residuals exploration is cheap.
    ent_coef=0.0,
    vf_coef=0.5,
    net_arch_pi=(256, 128),  # same networks as upstream
    net_arch_vf=(256, 128),
    activation="tanh",
    ortho_init=True,
    # std 0.37 of the residual bound (~3.7% of each root/wrist half range, ~28% for the fingers):
    # enough noise to find corrections without throwing the replayed trajectory away (upstream's
    # -1.6, std 0.2 of the full range, is for absolute actions).
    log_std_init=-1.0,
    adam_eps=1e-5,
    # Positions (std 0.02-0.06) next to velocities (std ~1.9): normalising lets the network see the
    # centimetre-scale errors a grasp depends on (rl/normalize.py).
    normalize_observations=True,
    # Zero mean action = residual 0 = replay the reference (see action_mode).
    action_init="zero",
    # Upstream's curriculum rule, checked 5x more often (runs are ~100x shorter) on fewer episodes.
    curriculum_every=200_000,
    curriculum_episodes=10,
    curriculum_threshold=0.95,
    eval_every=200_000,
    eval_episodes=20,
    checkpoint_every=500_000,
)

PRESETS: dict[str, Preset] = {"upstream": UPSTREAM, "fast": FAST}


def get_preset(name: str | Preset, **overrides: Any) -> Preset:
    """The preset ``name`` (or a Preset itself), with fields overridden by keyword.

    Raises:
        ValueError: unknown preset or field name.
    """
    if isinstance(name, Preset):
        base = name
    else:
        try:
            base = PRESETS[name]
        except KeyError:
            raise ValueError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}") from None
    if overrides:
        fields = {f.name for f in dataclasses.fields(Preset)}
        bad = sorted(set(overrides) - fields)
        if bad:
            raise ValueError(f"unknown preset field(s) {bad}; valid fields: {sorted(fields)}")
        base = dataclasses.replace(base, **overrides)
    base.validate()
    return base


def preset_from_dict(d: dict[str, Any]) -> Preset:
    """Inverse of ``Preset.to_dict`` (as stored in a run's config.json); unknown keys are rejected."""
    d = dict(d)
    for k in ("net_arch_pi", "net_arch_vf"):
        if k in d:
            d[k] = tuple(int(x) for x in d[k])
    fields = {f.name for f in dataclasses.fields(Preset)}
    bad = sorted(set(d) - fields)
    if bad:
        raise ValueError(f"unknown preset field(s) {bad} in stored config")
    p = Preset(**d)
    p.validate()
    return p
