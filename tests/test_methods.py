"""The five methods: a few steps on each game, loss falls on a tiny problem, EL value recovery."""

import dataclasses

import numpy as np
import pytest
import torch

from controllers.epigraph import EpigraphValue, least_level
from hjgames_env.games import GAMES, control_dim, make_game, sample_states, state_dim
from scalar_lq import ScalarLQ, exact_dataset
from training.groundtruth.dataset import Dataset
from training.learning.methods import METHODS, fit
from training.learning.settings import HybridSettings, SupervisedSettings, settings_for


def random_dataset(game, trajectories=4, points=5, seed=0, branches=False):
    """A dataset of random arrays (enough to run the loops, not to learn anything), with ``branches`` the
    per-class arrays of ``hjgames data --branches``."""
    n, m = state_dim(game), control_dim(game)
    rng = np.random.default_rng(seed)
    x = sample_states(game, "gt", trajectories * points, rng).reshape(trajectories, points, n)
    classes = len(game.interaction_classes)
    extras = {"branch_x": np.repeat(x[:, None], classes, 1),
              "branch_value": rng.normal(size=(trajectories, classes, points, 2)),
              "branch_costate": rng.normal(size=(trajectories, classes, points, 2, n)),
              "branch_converged": np.ones((trajectories, classes), bool),
              "interaction_class": np.arange(trajectories) % classes} if branches else {}
    return Dataset(t=np.tile(np.linspace(0, game.horizon, points), (trajectories, 1)), x=x,
                   value=rng.normal(size=(trajectories, points, 2)), costate=rng.normal(size=(trajectories, points, 2, n)),
                   control=np.zeros((trajectories, points, 2, m)), collision=np.zeros(trajectories, bool),
                   converged=np.array([True] * (trajectories - 1) + [False]), x0=x[:, 0], metadata={},
                   extras=extras)


@pytest.mark.parametrize("method", list(METHODS))
@pytest.mark.parametrize("name", sorted(GAMES))
def test_each_method_runs_a_few_steps_on_each_game(tmp_path, name, method):
    game = make_game(name)
    settings = METHODS[method].SETTINGS.tiny()
    trainer = fit(game, method, settings, tmp_path / "model.pt", random_dataset(game, branches=method == "branch"),
                  progress=False)
    assert trainer.iteration == trainer.total > 0
    assert np.isfinite(trainer.last_terms["total"])
    assert (tmp_path / "model.pt").exists() and (tmp_path / "model.pt.train.pt").exists()


@pytest.mark.parametrize("method", ["hl", "el"])
def test_structure_setting_reaches_the_network_and_checkpoint(tmp_path, method):
    """--structure player_input on the symmetric (na,na) intersection (default there: shared)."""
    from controllers import ValuePolicy

    game = make_game("intersection", types=("na", "na"))
    settings = dataclasses.replace(METHODS[method].SETTINGS.tiny(), structure="player_input")
    fit(game, method, settings, tmp_path / "model.pt", random_dataset(game), progress=False)
    policy = ValuePolicy.load(tmp_path / "model.pt")
    value = policy.value_function
    networks = [value.a, value.b] if method == "el" else [value]  # EL: both A and B networks
    assert [network.structure for network in networks] == ["player_input"] * len(networks)
    with pytest.raises(ValueError, match="unknown structure"):
        fit(game, "sl", dataclasses.replace(SupervisedSettings.tiny(), structure="ego"), tmp_path / "m.pt",
            random_dataset(game), progress=False)


def test_every_preset_exists_and_sl_needs_data(tmp_path):
    for method in METHODS:
        for name in GAMES:
            assert settings_for(method, name).iterations > 0
    with pytest.raises(ValueError, match="needs a BVP dataset"):
        fit(make_game("intersection"), "sl", SupervisedSettings.tiny(), tmp_path / "m.pt", None)


@pytest.mark.parametrize("method", ["sl", "hl", "pinn"])
def test_loss_falls_on_a_tiny_lq_problem(tmp_path, method):
    game = ScalarLQ()
    fields = {"batch_size": 64} if method == "sl" else {"collocation_size": 64}
    settings = dataclasses.replace(METHODS[method].SETTINGS.tiny(), **fields, hidden=(16, 16), iterations=300,
                                   learning_rate=1e-2,
                                   value_scale=1.0, log_every=10, checkpoint_every=1000)
    if method == "hl":
        settings = dataclasses.replace(settings, pretrain_iterations=20)
    trainer = fit(game, method, settings, tmp_path / "m.pt", exact_dataset(game), progress=False)
    rows = np.genfromtxt(trainer.log_path, delimiter=",", names=True, dtype=None, encoding=None)
    totals = rows["value"][rows["term"] == "total"]
    assert totals[-1] < 0.4 * totals[0]


def test_value_hardening_raises_the_slope_geometrically():
    from training.learning.methods.vh import slope

    settings = dataclasses.replace(METHODS["vh"].SETTINGS.tiny(), stages=5, initial_slope=0.05)
    slopes = [slope(stage, settings, 5.0) for stage in range(5)]
    assert np.isclose(slopes[0], 0.05) and np.isclose(slopes[-1], 5.0)
    assert np.all(np.diff(slopes) > 0)


def test_least_level_recovers_known_z_by_bisection():
    """Hand-made monotone augmented values: max(A, B - z) and exp(-z) - exp(-z0); infeasible rows give inf."""
    b = np.array([[3.0, 120.5], [-0.5, 7.25]])
    a = np.array([[-1.0, -2.0], [-0.1, 4.0]])  # last entry infeasible (A > 0)
    found = least_level(lambda z: np.maximum(a, b - z), -1.0, 300.0, b.shape)
    assert np.allclose(found[a <= 0], np.clip(b, -1.0, 300.0)[a <= 0], atol=1e-9)
    assert np.isinf(found[1, 1])
    z0 = np.array([0.3, 42.0])
    assert np.allclose(least_level(lambda z: np.exp(-z) - np.exp(-z0), -1.0, 100.0, z0.shape), z0, atol=1e-9)


class ConstantNetwork(torch.nn.Module):
    """Stand-in value network returning fixed values (B, 2) and costates (B, 2, n)."""

    def __init__(self, game, values, costate):
        super().__init__()
        self.game, self.values, self.costate = game, torch.tensor(values), torch.tensor(costate)

    def forward(self, time_to_go, state):
        return self.values.expand(len(state), 2)

    def value_and_costate_torch(self, time_to_go, state, create_graph=False):
        return self.forward(time_to_go, state), self.costate.expand(len(state), *self.costate.shape)


def test_epigraph_value_returns_b_where_feasible_and_agrees_with_bisection():
    game = make_game("intersection")
    n = state_dim(game)
    a = ConstantNetwork(game, [-1.0, 2.0], np.ones((2, n)))
    b = ConstantNetwork(game, [55.0, 10.0], 3 * np.ones((2, n)))
    value_function = EpigraphValue(a, b, -1e-4, 300.0)
    state = sample_states(game, "gt", 3, 0)
    values, costate = value_function.value_and_costate(np.ones(3), state)
    assert values.shape == (3, 2) and costate.shape == (3, 2, n)
    assert np.allclose(values[:, 0], 55.0) and np.allclose(values[:, 1], 300.0)  # player 2 infeasible: z_max
    assert np.allclose(costate[:, 0], 3.0) and np.all(costate[:, 1] > 1e5)  # p~ = dB/dx, else dA/dx / floor
    bisected = least_level(lambda z: value_function.augmented(np.ones(3), state, z), -1e-4, 300.0, (3, 2))
    assert np.allclose(bisected[:, 0], values[:, 0], atol=1e-8) and np.isinf(bisected[:, 1]).all()


def test_hybrid_preset_has_both_phases():
    settings = HybridSettings.preset("intersection")
    assert settings.pretrain_iterations > 0 and settings.iterations > 0


def test_swap_dataset_exchanges_players_and_is_an_involution():
    from hjgames_env.games import game_parameters

    game = make_game("intersection", types=("a", "na"))
    data = dataclasses.replace(random_dataset(game), metadata={"game": game_parameters(game)})
    swapped = data.swapped()
    assert swapped.metadata["game"]["types"] == ["na", "a"]
    assert np.allclose(swapped.x[..., :2], data.x[..., 2:])
    assert np.allclose(swapped.value[..., 0], data.value[..., 1])
    # lambda'_1 = d V_2 / d x' : player 2's own block becomes the first block
    assert np.allclose(swapped.costate[..., 0, :2], data.costate[..., 1, 2:])
    back = swapped.swapped()
    for name in ("x", "value", "costate", "control", "x0"):
        assert np.array_equal(getattr(back, name), getattr(data, name)), name
    assert back.metadata["game"] == game_parameters(game)


def test_collocation_domains_split_the_samples_and_unknown_names_fail_before_training(tmp_path):
    """'hj+xp' draws half the samples in each box; an unknown domain is refused by fit before any step."""
    from training.learning.methods.common import sample_states as sample_training_states

    game = make_game("intersection")
    states = sample_training_states(game, 1001, torch.Generator().manual_seed(0), "hj+xp").numpy()
    assert states.shape == (1001, 4)
    for part, name in ((states[:501], "hj"), (states[501:], "xp")):
        box = game.domains[name]
        assert np.all(part >= np.asarray(box.low, np.float32)) and np.all(part <= np.asarray(box.high, np.float32))
    assert states[501:, 0].max() <= 30.0 < states[:501, 0].max()  # the xp half stays in d in [15, 30]
    settings = dataclasses.replace(METHODS["hl"].SETTINGS.tiny(), collocation_domain="hj+nowhere")
    with pytest.raises(ValueError, match="unknown domain 'nowhere'"):
        fit(game, "hl", settings, tmp_path / "model.pt", random_dataset(game), progress=False)
    assert not (tmp_path / "model.pt").exists()


def test_future_constraint_is_the_worst_constraint_value_still_ahead():
    """Car 1 drives through the box while car 2 waits in it, on the (a,na) game: by hand, per player."""
    from training.learning.methods.common import SupervisedPoints, future_constraint

    game = make_game("intersection", types=("a", "na"))
    first = np.array([30.0, 33.0, 35.0, 37.0, 45.0])
    second = np.full(5, 36.5)  # the box centre, 2.25 m inside its edges
    trajectory = np.stack([first, np.full(5, 18.0), second, np.zeros(5)], -1)[None]
    labels = future_constraint(game, trajectory)
    # player 1 (a): c_1 = min(2.25 - |d_1 - 36.5|, 2.25) = 2.25 - |d_1 - 36.5| inside; the worst ahead is at 37.0
    assert np.allclose(labels[0, :, 0], [1.75, 1.75, 1.75, 1.75, 2.25 - 8.5])
    # player 2 (na): c_2 = min(inside(d_2, own na box), 2.25 - |d_1 - 36.5|): the same while car 2 sits deep inside
    assert np.allclose(labels[0, :, 1], labels[0, :, 0])
    dataset = Dataset(t=np.linspace(0, 3, 5)[None], x=trajectory, value=np.zeros((1, 5, 2)),
                      costate=np.zeros((1, 5, 2, 4)), control=np.zeros((1, 5, 2, 1)), collision=np.array([False]),
                      converged=np.array([True]), x0=trajectory[:, 0])
    points = SupervisedPoints(dataset, game, constraint_labels=True)
    torch.testing.assert_close(points.future_constraint, torch.as_tensor(labels.reshape(-1, 2), dtype=torch.float32))
    other = np.stack([np.full(5, 36.5), np.zeros(5), np.array([30.0, 32.0, 33.0, 33.5, 34.0]), np.full(5, 1.0)], -1)
    labels = future_constraint(game, other[None])  # car 2 creeps into the na box, not into the collision box
    assert np.all(labels[0, :, 0] < 0) and labels[0, -1, 1] > 0 > labels[0, 0, 0]


def test_epigraph_boundary_pins_each_network():
    """A(x, 0) = c(x) and B(x, 0) = g(x) give zero loss; an A off by one metre costs 1 (L1) even where g - z > c."""
    from training.learning.losses import epigraph_boundary_loss

    game = make_game("intersection")
    state = torch.as_tensor(sample_states(game, "hj", 64, 0))
    exact_a = lambda tau, x: game.constraint(x)  # noqa: E731
    exact_b = lambda tau, x: game.terminal_cost(x)  # noqa: E731
    assert epigraph_boundary_loss(game, exact_a, exact_b, state) < 1e-9
    shifted = lambda tau, x: game.constraint(x) + 1.0  # noqa: E731
    assert np.isclose(float(epigraph_boundary_loss(game, shifted, exact_b, state)), 1.0)


def test_supervised_el_keeps_only_trajectories_that_meet_its_constraint(tmp_path):
    """A colliding trajectory is dropped with a warning and counted in the metadata; none left is an error."""
    from controllers.epigraph import load as load_epigraph

    game = make_game("intersection")
    dataset = random_dataset(game)
    dataset.collision[0] = True
    with pytest.warns(RuntimeWarning, match="keeps 2 of 3 trajectories: 1 collide"):
        fit(game, "el", METHODS["el"].SETTINGS.tiny(), tmp_path / "m.pt", dataset, progress=False)
    counts = load_epigraph(tmp_path / "m.pt", game=game).metadata["el_supervision"]
    assert counts == {"trajectories": 3, "kept": 2, "colliding": 1, "violating_constraint": 0}
    dataset.collision[:] = True
    with pytest.raises(ValueError, match="none of the dataset's 3"):
        fit(game, "el", METHODS["el"].SETTINGS.tiny(), tmp_path / "m2.pt", dataset, progress=False)


def test_el_costate_loss_needs_data(tmp_path):
    with pytest.raises(ValueError, match="needs BVP data"):
        fit(make_game("intersection"), "el", dataclasses.replace(METHODS["el"].SETTINGS.tiny(), costate_loss=True),
            tmp_path / "m.pt", None, progress=False)


def test_supervised_el_fits_a_to_the_constraint_labels(tmp_path):
    """Pretraining alone on the LQ data: A moves to the constant label c = -1 and B's value error falls."""
    game = ScalarLQ()
    settings = dataclasses.replace(METHODS["el"].SETTINGS.tiny(), pretrain_iterations=300, iterations=1, hidden=(16, 16),
                                   learning_rate=1e-2, batch_size=64, collocation_size=64, log_every=10,
                                   checkpoint_every=1000, value_scale=1.0, costate_loss=True)
    trainer = fit(game, "el", settings, tmp_path / "m.pt", exact_dataset(game), progress=False)
    rows = np.genfromtxt(trainer.log_path, delimiter=",", names=True, dtype=None, encoding=None)
    for term in ("constraint", "value"):
        series = rows["value"][rows["term"] == term]
        assert series[-1] < 0.3 * series[0], term


def test_init_starts_hl_from_the_checkpoint_and_el_from_it_as_b(tmp_path):
    """--init: HL's network (EL's B network) starts from the SL checkpoint; another architecture is refused."""
    from controllers.checkpoint import load
    from controllers.epigraph import load as load_epigraph

    game = make_game("intersection")
    dataset = random_dataset(game)
    supervised = dataclasses.replace(SupervisedSettings.tiny(), hidden=(16, 16))
    fit(game, "sl", supervised, tmp_path / "sl.pt", dataset, progress=False)
    reference = load(tmp_path / "sl.pt", game=game).network.state_dict()
    still = {"hidden": (16, 16), "learning_rate": 1e-12, "final_learning_rate": 1e-12, "pretrain_iterations": 1,
             "iterations": 1}
    for method in ("hl", "el"):
        settings = dataclasses.replace(METHODS[method].SETTINGS.tiny(), **still)
        fit(game, method, settings, tmp_path / f"{method}.pt", dataset, progress=False, init=str(tmp_path / "sl.pt"))
        started = (load_epigraph(tmp_path / "el.pt", game=game).b if method == "el"
                   else load(tmp_path / "hl.pt", game=game).network)
        for name, tensor in started.state_dict().items():
            torch.testing.assert_close(tensor, reference[name], atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="architecture"):  # same shapes, another output scale: refused, not loaded
        fit(game, "el", dataclasses.replace(METHODS["el"].SETTINGS.tiny(), hidden=(16, 16), value_scale=1.0), tmp_path / "x.pt",
            dataset, progress=False, init=str(tmp_path / "sl.pt"))
