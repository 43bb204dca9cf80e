"""Route choice, the route-drive loop and what a source names (pslam.eval.routes, pslam.eval.sources)."""
from types import SimpleNamespace

import numpy as np
import pytest

from pslam.eval.routes import choose_route, drive_route
from pslam.eval.sources import is_log


def world(**routes):
    return SimpleNamespace(name="w", routes={k: np.array(v, float) for k, v in routes.items()})


def test_choose_route_named_else_tour_else_first():
    w = world(a=[[0, 0], [1, 0]], tour=[[0, 0], [0, 1]])
    assert choose_route(w)[0] == "tour"
    name, wp = choose_route(w, "a")
    assert name == "a" and wp.tolist() == [[0, 0], [1, 0]]
    assert choose_route(world(b=[[0, 0], [2, 0]], a=[[0, 0], [1, 0]]))[0] == "b"   # the first one
    with pytest.raises(ValueError, match="no route 'c'"):
        choose_route(w, "c")
    with pytest.raises(ValueError, match="no scripted routes"):
        choose_route(world(), "tour")
    with pytest.raises(ValueError, match="no scripted routes"):   # no hand-made fallback, even for "office"
        choose_route(SimpleNamespace(name="office", routes={}))


class CountingEnv:
    def __init__(self):
        self.actions = []

    def step(self, action):
        self.actions.append(float(action[0]))
        return {}, 0.0, False, False, {"pose": np.zeros(3)}


class FollowerDoneAfter:
    """Done on its ``n``-th call, which then returns the zero action (as WaypointFollower does)."""

    def __init__(self, n):
        self.n, self.calls, self.done = n, 0, False

    def __call__(self, obs, info):
        self.calls += 1
        self.done = self.calls >= self.n
        return np.zeros(2) if self.done else np.ones(2)


@pytest.mark.parametrize("stop_action, steps", [(True, 3), (False, 2)])
def test_drive_route_ends_with_or_before_the_stop_action(stop_action, steps):
    env, follower = CountingEnv(), FollowerDoneAfter(3)
    out = list(drive_route(env, follower, {}, {"pose": np.zeros(3)}, 10, step_stop_action=stop_action))
    assert len(out) == steps and follower.done
    assert env.actions == [1.0, 1.0, 0.0][:steps]


def test_drive_route_step_limit():
    env, follower = CountingEnv(), FollowerDoneAfter(100)
    assert len(list(drive_route(env, follower, {}, {}, 5))) == 5 and not follower.done


def test_is_log(tmp_path):
    assert is_log("intel") and is_log("x/intel-corrected.log.gz") and is_log("a.clf") and is_log("B.LOG")
    assert not is_log("office") and not is_log("gen:3") and not is_log("world.yaml")
    (tmp_path / "scans").write_text("")                  # an existing file that is no world file
    (tmp_path / "w.yml").write_text("")
    assert is_log(str(tmp_path / "scans")) and not is_log(str(tmp_path / "w.yml"))


def test_every_data_set_log_is_a_source_by_name_or_path(carmen_dir, monkeypatch, tmp_path):
    from pslam.eval.sources import dataset_log_name, load_source
    for name in ("intel", "freiburg-079", "infinite-corridor", "edmonton", "belgioioso"):
        assert is_log(name) and dataset_log_name(name) == carmen_dir / f"{name}-corrected.log.gz"
    by_name = load_source("edmonton", max_scans=5)
    by_path = load_source(str(carmen_dir / "edmonton-corrected.log.gz"), max_scans=5)
    assert len(by_name.poses) == len(by_path.poses) == 5
    assert np.array_equal(by_name.poses, by_path.poses)
    monkeypatch.setenv("PSLAM_DATASETS", str(tmp_path))              # an empty folder, no carmen/ in it
    monkeypatch.chdir(tmp_path)
    import pslam.io.datasets as ds
    monkeypatch.setattr(ds, "_candidates", lambda: [tmp_path])
    with pytest.raises(FileNotFoundError, match="edmonton-corrected.log.gz not found"):
        load_source("edmonton")
