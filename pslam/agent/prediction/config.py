"""Parameters of the structure predictor (:class:`PredictorConfig`).

Kept apart from :mod:`pslam.agent.prediction.predictor`, which runs the steps they govern; the
predictor re-exports the class, so ``from pslam.agent.prediction.predictor import PredictorConfig``
keeps working.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from pslam.agent.prediction.corridor import CorridorConfig
from pslam.agent.prediction.features import FeatureParams
from pslam.agent.prediction.hypothesis import VerificationConfig
from pslam.agent.prediction.registration import RegistrationConfig

PREDICTION_METHODS = ("registration", "learned", "both")


@dataclass(frozen=True)
class PredictorConfig:
    """Predictor parameters.

    ``window_m``: side d_s of the target window (m). ``psi_threshold``: accept a hypothesis when
    the best Ψ reaches it; the default 0.8 is the lowest threshold whose pooled hit rates over the
    office and generated offices 0-4 (``pslam eval threshold``) keep the 1-cell-tolerance
    predicted-occupied precision ≥ 95 % and the hypothesis hit rate ≥ 90 %, i.e. the one that
    predicts the most area under those two bounds. ``max_targets``: targets per call.
    ``target_strategy``: ``size``, ``nearest`` or ``size_over_distance``
    (:func:`~pslam.agent.prediction.frontier.select_targets`).
    ``min_frontier_m``: smallest frontier cluster (m of frontier cells). ``min_unknown_m2``: smallest
    unknown region worth predicting. ``min_gain_m2``: smallest new predicted area per hypothesis.
    ``min_shift_frac``: the reference must be at least this × d_s away from the target (f' ≠ f).
    ``prune_disconnected``: drop predictions cut off from the observed free space at every call
    (:meth:`~pslam.agent.prediction.hypothesis.HypothesisLayer.prune_disconnected`). ``walls_only``:
    predict as occupied only reference cells on extracted wall lines (not clutter such as
    furniture). ``window_shift``: the window moves up to this × d_s from the frontier towards the
    unknown (:meth:`StructurePredictor.window_for`). ``confine`` / ``wall_cells`` / ``door_m``: see
    the module docstring (``door_m``: openings up to this wide separate spaces).
    ``include_occupied_frontiers``: also target walls next to unknown space. ``ends_fallback``: a
    window with no corner registers on its free wall ends instead (door jambs:
    :func:`~pslam.agent.prediction.features.extract_ends`; a window with corners still uses corners
    only) — so a row of doors seen along a corridor ahead, with no corner in view, can still be
    matched to rooms already mapped. ``chain``: frontiers, local structure and references are taken
    from the combined map (observed ∪ live predictions), so hypotheses extend hypotheses — how a
    space the robot can never enter (the office's barred wing) gets filled beyond the part it
    glimpsed; new cells are still only ever written into cells unknown in the observed map. A
    hypothesis whose window or copied reference used predicted cells has
    :attr:`~pslam.agent.prediction.hypothesis.Hypothesis.chained` True. ``retry_known_frac``: retry
    a failed target once this share of its window changed. ``features`` / ``registration`` /
    ``verification``: sub-configs (``registration.min_gain`` and ``min_shift`` are overridden from
    the metric values here). ``method``: ``registration`` (the P-SLAM steps above), ``learned`` (a
    U-Net completes the map at the same targets: :mod:`pslam.agent.prediction.learned`, needs torch)
    or ``both`` (registration first, then the network); ``learned_threshold``: confidence τ for the
    network's cells (0: the validated thresholds stored with the weights); ``learned_weights``: a
    weights file ("" = the shipped ones). ``outline_gap_m`` / ``outline_wall_m``: the building
    outline — an unobserved gap of up to ``outline_gap_m`` between two collinear wall pieces at least
    ``outline_wall_m`` long is a wall to the confinement (:mod:`pslam.agent.prediction.outline`;
    0 = off, the default; ``pslam reproduce office`` uses 3 m). Off by default because, with the RBPF
    in the exploration envs, it made exploring longer: ``pslam evaluate --worlds gen:0-19`` with 3 m
    gave travel to 85 % correct coverage 36.7 / 43.3 / 36.8 m (policy / nearest frontier /
    prediction-aware) against 32.8 / 42.2 / 35.2 m without, although with known poses it raises the
    generated offices' occupied precision 87.6 → 88.0 % (``pslam eval hitrate``). ``corridor``:
    corridor continuation where registration left a target without a prediction
    (:mod:`pslam.agent.prediction.corridor`; ``length_m`` 0 = off, the default; 6 m in ``pslam
    reproduce l-corridor``). Its hypotheses *yield*: registration still targets frontiers over
    their cells and takes the cells it predicts (``HypothesisLayer.add(take_yielding=True)``).
    With that the generated offices keep their occupied precision (87.8 % with it, 87.6 % without;
    86.8 % before yielding), but it is off by default: the exploration envs and the learned policy
    were evaluated without it, and it predicts more outside the L-corridor (docs/learned_predictor.md).
    ``gap_walls_m``: predict as wall the unobserved gaps of up to this length between two collinear
    wall pieces (the outline's rule, :func:`~pslam.agent.prediction.outline.gap_barriers`, with
    ``outline_wall_m``), one hypothesis per gap, before any target is tried; found within the
    ``gap_walls_window_m`` square around the robot (where a gap appears: when its second piece is
    seen). 0 = off, the default. ``learned_walls``: the network predicts walls too (True, the
    default) or floor only (its walls still bound the confinement) — on the five real logs its walls
    are 13-45 % right at strict cells, gap walls of up to 2 m 86-96 % (docs/learned_predictor.md).
    ``learned_free_precision`` / ``learned_occ_precision``: choose the network's τ for that class
    online, per building, as the lowest (not below the validated τ) at which the cells it scored
    while unknown and has since observed were at least this share right
    (:mod:`pslam.agent.prediction.calibration`; nothing of the class is predicted until 2,000 such
    cells are in, or when no τ reaches it). 0 = off, the default. ``align_walls``: registration's
    predicted walls one cell beside the line of an observed wall (at least ``outline_wall_m`` long)
    move onto it, and those on no such line and at least ``unsupported_walls_m`` from every
    observed wall (0 = keep them) are not predicted (:mod:`pslam.agent.prediction.wall_alignment`;
    generated offices 100-139: predicted-occupied precision 82.7 → 90.0 % with the registration's
    ``snap_deg``, at the same predicted area; docs/learned_predictor.md, session 20); given the fine
    map (``StructurePredictor.step(..., fine=)``, as ``pslam eval hitrate`` does), a wall predicted on
    the hidden side of an observed one is kept only where that wall reaches it (93.2 %, session 21).
    """

    window_m: float = 6.0
    psi_threshold: float = 0.8
    max_targets: int = 3
    target_strategy: str = "size"
    min_frontier_m: float = 0.5
    min_unknown_m2: float = 1.0
    min_gain_m2: float = 1.0
    min_shift_frac: float = 0.5
    confine: bool = True
    wall_cells: int = 2
    door_m: float = 1.0
    window_shift: float = 0.0
    walls_only: bool = False
    prune_disconnected: bool = True
    include_occupied_frontiers: bool = False
    chain: bool = False
    ends_fallback: bool = False
    retry_known_frac: float = 0.03
    method: str = "registration"
    learned_threshold: float = 0.0
    learned_weights: str = ""
    outline_gap_m: float = 0.0
    outline_wall_m: float = 1.0
    gap_walls_m: float = 0.0
    gap_walls_window_m: float = 20.0
    learned_walls: bool = True
    learned_free_precision: float = 0.0
    learned_occ_precision: float = 0.0
    align_walls: bool = True
    unsupported_walls_m: float = 1.2
    features: FeatureParams = field(default_factory=FeatureParams)
    registration: RegistrationConfig = field(default_factory=RegistrationConfig)
    verification: VerificationConfig = field(default_factory=VerificationConfig)
    corridor: CorridorConfig = field(default_factory=CorridorConfig)

    def __post_init__(self):
        for name in ("window_m", "min_frontier_m", "min_unknown_m2", "min_gain_m2", "gap_walls_window_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"PredictorConfig.{name} must be a finite value > 0, got {v!r}")
        if not 0.0 <= self.psi_threshold <= 1.0:
            raise ValueError(f"PredictorConfig.psi_threshold must be in [0, 1], got {self.psi_threshold!r}")
        if self.max_targets < 0 or self.wall_cells < 0:
            raise ValueError("PredictorConfig.max_targets and wall_cells must be >= 0")
        if not 0 <= self.min_shift_frac <= 2:
            raise ValueError(f"PredictorConfig.min_shift_frac must be in [0, 2], got {self.min_shift_frac!r}")
        if self.method not in PREDICTION_METHODS:
            raise ValueError(f"PredictorConfig.method must be one of {PREDICTION_METHODS}, got {self.method!r}")
        if not all(math.isfinite(v) and v >= 0 for v in (self.outline_gap_m, self.gap_walls_m)) \
                or not self.outline_wall_m > 0:
            raise ValueError("PredictorConfig.outline_gap_m and gap_walls_m must be >= 0 and outline_wall_m > 0")
        if not 0.0 <= self.learned_threshold < 1.0:
            raise ValueError(f"PredictorConfig.learned_threshold must be in [0, 1), got {self.learned_threshold!r}")
        if not (math.isfinite(self.unsupported_walls_m) and self.unsupported_walls_m >= 0):
            raise ValueError(f"PredictorConfig.unsupported_walls_m must be >= 0, got {self.unsupported_walls_m!r}")
        for name in ("learned_free_precision", "learned_occ_precision"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(f"PredictorConfig.{name} must be in [0, 1) (0 = off), got {getattr(self, name)!r}")
