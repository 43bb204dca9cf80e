"""The learned structure predictor: shipped weights, predictions in the shared layer, refusals,
a tiny training run, determinism."""

import sys
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from pslam.agent.prediction.learned import DEFAULT_WEIGHTS, WINDOW, crop_origin, load_model, require_torch  # noqa: E402
from pslam.agent.prediction.predictor import PredictorConfig, StructurePredictor  # noqa: E402
from pslam.core.geometry import GridSpec  # noqa: E402


def _corridor(known_to: int = 70):
    """A 0.1 m raster (100 × 160 cells): an east-west corridor 2 m wide (walls on rows 40 and 61),
    observed from column 5 up to ``known_to``; its far end is unknown, and so is all but a wall's
    thickness outside it."""
    tri = np.full((100, 160), -1, np.int8)
    tri[41:61, 5:known_to] = 0
    tri[40, 5:known_to] = 1
    tri[61, 5:known_to] = 1
    tri[40:62, 5] = 1
    return tri, GridSpec(0.1, 0.0, 0.0, 160, 100)


def test_shipped_weights_load():
    model, meta = load_model()
    assert DEFAULT_WEIGHTS.is_file() and DEFAULT_WEIGHTS.stat().st_size < 5_000_000
    assert meta["resolution"] == pytest.approx(0.1) and meta["window"] == WINDOW
    assert 0.5 <= meta["tau_occ"] < 1 and 0.5 <= meta["tau_free"] < 1
    n = sum(p.numel() for p in model.parameters())
    assert 100_000 < n < 1_000_000
    assert int(meta["train_seeds"].split("-")[0]) >= 1000          # never the evaluation seeds 0-99


@pytest.fixture(scope="module")
def office_snapshot():
    """The 0.1 m tri-state map of generated office 500 (neither a training nor an evaluation seed)
    after the first 150 scans of its route with exact sensors, mapped as the hit-rate evaluation
    maps, and the world's occupancy on the same raster."""
    from pslam.agent.slam.occupancy_grid import GridConfig, MapStore
    from pslam.core.tristate import downsample_tristate
    from pslam.eval.hitrate import EvalConfig
    from pslam.eval.prediction_runs import simulate_run
    from pslam.sim.world.office_generator import generate_office

    ec = EvalConfig()
    run = simulate_run(generate_office(500), max_steps=160)
    gc = GridConfig(resolution=ec.map_resolution, bounds=run.bounds, usable_range=ec.usable_range)
    grid = MapStore(gc).new_grid()
    for k in range(150):
        grid.integrate_scan(run.poses[k], run.ranges[k], run.angles, run.max_range)
    tri, spec = downsample_tristate(grid.tri_state(), ec.factor, grid.spec, ec.offset)
    gt, _ = run.world.occupancy_raster(spec=spec)
    return tri, spec, gt


@pytest.mark.parametrize("method", ["learned", "both"])
def test_a_partly_seen_office_is_completed_into_the_layer_mostly_right(method, office_snapshot):
    tri, spec, gt = office_snapshot
    pred = StructurePredictor(spec, PredictorConfig(method=method))
    res = pred.step(tri, step=3)
    assert res.new, [a.reason for a in res.attempts]
    for h in res.new:
        assert (tri[h.rows, h.cols] < 0).all()                     # only unknown cells are predicted
        assert pred.layer.state[h.rows, h.cols].tolist() == h.states.tolist() and h.created == 3
    view = pred.view(tri)
    assert (view[tri >= 0] == tri[tri >= 0]).all()                 # observed cells unchanged
    free, occ = pred.layer.state == 0, pred.layer.state == 1
    assert free.sum() > 1000 and occ.sum() > 20                    # floor and walls (~4500 and ~100 cells)
    assert (gt[free] == 0).mean() > 0.95 and (gt[occ] == 1).mean() > 0.8    # 99 % / 96 % right
    assert pred.attempted.any()


def test_learned_walls_off_predicts_the_same_floor_and_no_wall(office_snapshot):
    tri, spec, _ = office_snapshot
    both = StructurePredictor(spec, PredictorConfig(method="learned"))
    floor = StructurePredictor(spec, PredictorConfig(method="learned", learned_walls=False))
    both.step(tri)
    floor.step(tri)
    assert (both.layer.state == 1).sum() > 20 and not (floor.layer.state == 1).any()
    assert ((floor.layer.state == 0) == (both.layer.state == 0)).all()     # its walls still bound the floor


def test_wrong_resolution_is_refused():
    tri, _ = _corridor()
    with pytest.raises(ValueError, match=r"0\.1 m prediction raster, got 0\.05 m"):
        StructurePredictor(GridSpec(0.05, 0.0, 0.0, 160, 100), PredictorConfig(method="learned"))


def test_unknown_method_and_missing_torch(monkeypatch):
    with pytest.raises(ValueError, match="method must be one of"):
        PredictorConfig(method="neural")
    monkeypatch.setitem(sys.modules, "torch", None)
    with pytest.raises(ImportError, match=r"pip install 'pslam\[learned\]'"):
        require_torch()


def test_predictions_are_deterministic(office_snapshot):
    tri, spec, _ = office_snapshot
    states = []
    for _ in range(2):
        pred = StructurePredictor(spec, PredictorConfig(method="learned"))
        pred.step(tri)
        states.append(pred.layer.state.copy())
    assert np.array_equal(*states) and (states[0] >= 0).any()


def test_crop_moves_towards_the_unknown():
    tri, _ = _corridor()
    r0, c0 = crop_origin(tri, (50, 69))
    assert c0 > 69 - WINDOW // 2                                   # shifted east, into the unknown


def test_tiny_training_run_writes_weights_and_is_deterministic(tmp_path):
    from pslam.learning.predictor_training import train_predictor

    t0 = time.perf_counter()
    kw = dict(epochs=1, max_sim_steps=150, snap_every=40, max_train_steps=1, progress=False)
    s = train_predictor(tmp_path / "a", [1000, 1001], **kw)
    assert time.perf_counter() - t0 < 60       # ~10 s on an idle 2-core machine, mostly the simulator set-up
    assert (tmp_path / "a" / "unet64.pt").is_file() and (tmp_path / "a" / "training.json").is_file()
    assert s["train_crops"] > 0 and s["val_seeds"] == "1001-1001"
    model, meta = load_model(tmp_path / "a" / "unet64.pt")
    assert meta["resolution"] == pytest.approx(0.1)
    # same seed, same data (cached run rebuilt from scratch) -> the same weights
    from pslam.learning.predictor_training import CropSet, train_model
    rng = np.random.default_rng(0)
    data = CropSet(rng.integers(-1, 2, (8, WINDOW, WINDOW)).astype(np.int8),
                   rng.integers(-1, 3, (8, WINDOW, WINDOW)).astype(np.int8), np.zeros(8, np.int64))
    a, _ = train_model(data, 1, 4, seed=5, progress=False)
    b, _ = train_model(data, 1, 4, seed=5, progress=False)
    for (ka, va), (_, vb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(va, vb), ka


def test_training_refuses_evaluation_seeds(tmp_path):
    from pslam.learning.predictor_training import train_predictor

    with pytest.raises(ValueError, match="evaluation seeds"):
        train_predictor(tmp_path, [3, 1000])


@pytest.mark.parametrize("content", [b"garbage", None])
def test_a_bad_weights_file_is_a_value_error_naming_it(tmp_path, content):
    path = tmp_path / "bad.pt"
    if content is None:
        torch.save({"state_dict": {}}, path)                       # a torch file without meta
    else:
        path.write_bytes(content)
    with pytest.raises(ValueError, match=r"bad\.pt: not a learned-predictor weights file"):
        load_model(path)


def test_training_losses_are_means_over_the_batches_run():
    from pslam.learning.predictor_training import CropSet, _seed_text, train_model

    rng = np.random.default_rng(0)
    data = CropSet(rng.integers(-1, 2, (8, WINDOW, WINDOW)).astype(np.int8),
                   rng.integers(-1, 3, (8, WINDOW, WINDOW)).astype(np.int8), np.zeros(8, np.int64))
    _, full = train_model(data, 1, 4, seed=1, progress=False)               # 2 batches
    _, cut = train_model(data, 1, 4, seed=1, max_steps=1, progress=False)   # the first of them only
    assert len(full) == len(cut) == 1
    assert cut[0] == pytest.approx(full[0], rel=0.1)    # the first batch's loss (~ln 3), not half of it
    assert _seed_text([1000, 1001, 1002, 1010]) == "1000-1002,1010-1010"


def test_occupied_class_weight_makes_the_network_call_more_cells_walls():
    from pslam.agent.prediction.learned import OCC_CLASS, predict_proba
    from pslam.learning.predictor_training import CropSet, train_model

    rng = np.random.default_rng(0)
    labels = rng.choice(np.array([0, 1, 2], np.int8), (8, WINDOW, WINDOW), p=[0.6, 0.1, 0.3])
    data = CropSet(np.full((8, WINDOW, WINDOW), -1, np.int8), labels, np.zeros(8, np.int64))
    share = []
    for w in (1.0, 10.0):
        model, _ = train_model(data, 3, 4, seed=2, progress=False, occ_weight=w)
        p = predict_proba(model, data.crops[:2])
        share.append(float((p.argmax(1) == OCC_CLASS).mean()))
    assert share[0] < 0.05 and share[1] > 0.5         # walls are 10 % of the cells: argmax never picks them unweighted


def test_calibrated_floor_waits_for_evidence_then_takes_the_building_s_threshold(office_snapshot):
    tri, spec, gt = office_snapshot
    pred = StructurePredictor(spec, PredictorConfig(method="learned", learned_walls=False,
                                                    learned_free_precision=0.9))
    first = pred.step(tri, step=0)
    assert not first.new and not (pred.layer.state == 0).any()       # no evidence yet: no floor
    cal = pred.learned.calibrators["free"]
    scored = ~np.isnan(cal.best.reshape(tri.shape))
    assert scored.sum() > 2000 and (tri[scored] < 0).all()           # the crops' unknown cells
    seen = tri.copy()                                                # the robot sees half of them
    half = scored & (np.arange(tri.shape[1])[None, :] % 2 == 0) & (gt >= 0)
    seen[half] = gt[half]
    for k in range(1, 2 + cal._settling.maxlen):                     # outcomes are taken `settle` calls on
        pred.step(seen, step=k)
    prec, n = cal.precision_at(pred.learned.tau_free)
    assert n >= 2000 and prec >= 0.9
    assert np.isfinite(pred.learned.tau_free) and pred.learned.tau_free >= float(pred.learned.meta["tau_free"])
    assert (pred.layer.state == 0).sum() > 500                       # and predicts floor again
    rep = pred.learned.calibration_report()["free"]
    assert rep["tau"] == pred.learned.tau_free and rep["estimated_precision"] == prec and rep["observed_cells"] == n


def test_walls_calibrated_away_still_bound_the_floor(office_snapshot):
    tri, spec, _ = office_snapshot
    calibrated = StructurePredictor(spec, PredictorConfig(method="learned", learned_occ_precision=0.9))
    floor_only = StructurePredictor(spec, PredictorConfig(method="learned", learned_walls=False))
    calibrated.step(tri)
    floor_only.step(tri)
    assert calibrated.learned.tau_occ == float("inf") and not (calibrated.layer.state == 1).any()
    assert ((calibrated.layer.state == 0) == (floor_only.layer.state == 0)).all()
    assert (floor_only.layer.state == 0).sum() > 1000
