"""Branch value models: the selection rule, feasibility masking, a known jump fitted, the plumbing, branch datasets."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import pickle
from typing import ClassVar

import numpy as np
import pytest
import torch

from dataset_fixtures import FAST
from scalar_lq import ExactValue, ScalarLQ
from controllers import BeliefAgents, ValuePolicy
from controllers.branch import BranchValueFunction, BranchValueNetwork, select_branch
from hjgames_env.games import make_game, sample_states
from training.groundtruth.data import generate
from training.groundtruth.dataset import Dataset
from training.learning.methods import METHODS, fit
from training.learning.methods.branch import BranchPoints, feasibility_weights, residual_terms, weighted_residual
from training.learning.settings import BranchSettings

GAME = make_game("intersection", types=("a", "a"))


def test_selection_is_the_brute_force_argmin_over_feasible_classes():
    generator = np.random.default_rng(0)
    totals = generator.normal(size=(500, 3)) * 100
    feasible = generator.random((500, 3)) < 0.6
    expected = []
    for row, allowed in zip(totals, feasible):
        candidates = [k for k in range(3) if allowed[k]] or [0, 1, 2]
        expected.append(min(candidates, key=lambda k: row[k]))
    assert np.array_equal(select_branch(totals, feasible), expected)
    assert torch.equal(select_branch(torch.as_tensor(totals), torch.as_tensor(feasible)), torch.as_tensor(expected))


def test_an_infeasible_cheaper_class_never_wins():
    totals = np.array([[1.0, 5.0], [1.0, 5.0], [9.0, 5.0]])
    feasible = np.array([[False, True], [False, False], [True, True]])
    assert select_branch(totals, feasible).tolist() == [1, 0, 1]  # masked; none feasible: all compete; plain argmin


def jump_dataset(count: int = 400, steps: int = 4, costates: np.ndarray | None = None,
                 collides: np.ndarray | None = None, collision_cost: float = 0.0) -> dict:
    """Class 0 (V = 10, 1000) exists where d1 > d2, class 1 (V = 1000, 20) everywhere: V jumps at d1 = d2; the
    costates are 0, or class k's constant ``costates[k]`` (2, n): then, as in an open-loop equilibrium, not the
    gradient of the class's value; ``collides`` (N, C): the ``branch_collision`` array (absent when None), a colliding
    equilibrium costing each player ``collision_cost`` more."""
    x0 = sample_states(GAME, "hj", count, np.random.default_rng(1))
    t = np.linspace(0.0, GAME.horizon, steps)
    exists = np.stack([x0[:, 0] > x0[:, 2], np.ones(count, bool)], 1)
    constants = np.array([[10.0, 1000.0], [1000.0, 20.0]])
    path = np.repeat(x0[:, None, None], 2, 1).repeat(steps, 2)  # (N, C, K, n): the state held still
    value = np.broadcast_to(constants[None, :, None], (count, 2, steps, 2)).copy()
    if collides is not None:
        value[collides] += collision_cost
    value[~exists] = np.nan
    path[~exists] = np.nan
    costate = np.where(np.isnan(value[..., None]), np.nan, 0.0) * np.ones((1, 1, 1, 1, 4))
    if costates is not None:
        costate = costate + np.asarray(costates)[None, :, None]
    selected = np.where(exists[:, 0], 0, 1)
    rows = np.arange(count)
    chosen = lambda array: array[rows, selected]  # noqa: E731 - the selected class's arrays
    return Dataset.from_arrays({
        "t": np.broadcast_to(t, (count, steps)), "x0": x0, "x": chosen(path), "value": chosen(value),
        "costate": chosen(costate), "control": np.zeros((count, steps, 2, 1)),
        "collision": np.zeros(count, bool) if collides is None else chosen(collides),
        "converged": np.ones(count, bool), "branch_x": path, "branch_value": value, "branch_costate": costate,
        "branch_converged": exists, "interaction_class": selected,
        **({} if collides is None else {"branch_collision": collides})})


def test_a_known_jump_is_fitted(tmp_path):
    dataset = jump_dataset()
    settings = dataclasses.replace(BranchSettings.tiny(), iterations=300, batch_size=128, hidden=(16, 16),
                                   feasibility_hidden=(16,), learning_rate=1e-2, final_learning_rate=1e-3)
    fit(GAME, "branch", settings, tmp_path / "jump.pt", dataset, progress=False)
    policy = ValuePolicy.load(tmp_path / "jump.pt")
    probe = sample_states(GAME, "hj", 300, np.random.default_rng(2))
    clear = np.abs(probe[:, 0] - probe[:, 2]) > 5.0  # away from the jump's line d1 = d2 (the hj box spans 90 m)
    values, _ = policy.value_and_costate(np.full(len(probe), GAME.horizon), probe)
    expected = np.where((probe[:, 0] > probe[:, 2])[:, None], [10.0, 1000.0], [1000.0, 20.0])
    error = np.abs(values - expected)[clear]
    assert np.median(error) < 5.0 and np.mean(error > 100) < 0.02  # a jump of 990 held on both sides


def test_costate_heads_fit_costates_that_are_not_the_values_gradient(tmp_path):
    costates = np.array([[[2.0, -1.0, 0.5, 0.0], [0.0, 3.0, -2.0, 1.0]],
                         [[-4.0, 0.0, 1.0, 2.0], [1.0, 1.0, 0.0, -3.0]]])  # (C, 2, n), values constant per class
    dataset = jump_dataset(costates=costates)
    settings = dataclasses.replace(BranchSettings.tiny(), iterations=300, batch_size=128, hidden=(16, 16),
                                   feasibility_hidden=(16,), learning_rate=1e-2, final_learning_rate=1e-3,
                                   control="costate", costate_weight=0.0)
    trainer = fit(GAME, "branch", settings, tmp_path / "costate.pt", dataset, progress=False)
    assert {"costate_head_0", "costate_head_1"} <= set(trainer.last_terms)
    policy = ValuePolicy.load(tmp_path / "costate.pt")
    assert policy.value_function.network.control == "costate"
    probe = sample_states(GAME, "hj", 300, np.random.default_rng(2))
    clear = np.abs(probe[:, 0] - probe[:, 2]) > 5.0
    values, costate = policy.value_and_costate(np.full(len(probe), GAME.horizon), probe)
    first = (probe[:, 0] > probe[:, 2])
    expected_values = np.where(first[:, None], [10.0, 1000.0], [1000.0, 20.0])
    expected_costate = np.where(first[:, None, None], costates[0], costates[1])
    assert np.median(np.abs(values - expected_values)[clear]) < 5.0  # the jump is held with C2 = 0
    assert np.median(np.abs(costate - expected_costate)[clear]) < 0.3  # and the controls' costates are the data's
    controls = policy.controls(np.full(len(probe), GAME.horizon), probe)
    np.testing.assert_allclose(controls, GAME.optimal_control(probe, costate))


def test_a_costate_head_has_the_scale_of_a_value_gradient_and_checks_its_inputs():
    from controllers.costate_network import CostateNetwork

    torch.manual_seed(0)
    network = CostateNetwork(GAME, hidden=(8,), value_scale=50.0).double()
    states = torch.as_tensor(sample_states(GAME, "hj", 5, np.random.default_rng(0)))
    time_to_go = torch.full((5,), 1.5, dtype=torch.float64)
    box = GAME.domains["hj"]
    inputs = torch.cat([torch.zeros(5, 1, dtype=torch.float64), (states - torch.as_tensor(box.center))
                        / torch.as_tensor(box.half_width)], 1)  # tau_hat = 0 at tau = T / 2
    expected = 50.0 * network.mlp(inputs).reshape(5, 2, 4) / torch.as_tensor(box.half_width)
    torch.testing.assert_close(network(time_to_go, states), expected)
    with pytest.raises(ValueError, match="shape"):
        network(time_to_go, states[:, :3])


def untrained(game=GAME, control: str = "gradient") -> BranchValueNetwork:
    torch.manual_seed(0)
    return BranchValueNetwork(game, hidden=(8, 8), feasibility_hidden=(4,), value_scale=50.0,
                              control=control).double()


def test_a_costate_control_checkpoint_round_trips_and_acts_on_the_selected_costate_head(tmp_path):
    from controllers.branch import load, save

    network = untrained(control="costate")
    assert len(network.costate_heads) == len(network.heads) and network.architecture["control"] == "costate"
    loaded = load(save(tmp_path / "costate.pt", network, {"method": "branch"}), GAME)
    assert loaded.network.control == "costate"
    states = sample_states(GAME, "xp", 64, np.random.default_rng(3))
    time_to_go = np.linspace(0.0, GAME.horizon, 64)
    values, costate = loaded.value_and_costate(time_to_go, states)
    tensors = torch.as_tensor(time_to_go), torch.as_tensor(states)
    choice = network.selected(*tensors).numpy()
    expected = network.head_costates(*tensors).detach().numpy()[np.arange(64), choice]
    np.testing.assert_allclose(costate, expected, rtol=1e-4, atol=1e-6)  # the checkpoint is float32
    np.testing.assert_allclose(values, network(*tensors).detach().numpy(), rtol=1e-4, atol=1e-4)
    gradient = BranchValueFunction(untrained()).value_and_costate(time_to_go, states)[1]
    assert not np.allclose(costate, gradient)  # the heads' costates, not the value heads' gradients
    assert load(save(tmp_path / "gradient.pt", untrained()), GAME).network.control == "gradient"
    with pytest.raises(ValueError, match="control"):
        BranchSettings(control="value")
    with pytest.raises(ValueError, match="control"):
        BranchValueNetwork(GAME, control="value")


def test_feasibility_and_costate_heads_run_folded_on_either_backend():
    """The feasibility logits and every costate head, folded onto physical inputs (controllers.fast.FastMLP), equal
    the torch modules on the kernel and on the torch path."""
    from controllers.fast import FastMLP

    network = untrained(control="costate")
    states = sample_states(GAME, "hj", 200, np.random.default_rng(4), "uniform")
    time_to_go = np.random.default_rng(5).uniform(0.0, GAME.horizon, 200)
    tensors = torch.as_tensor(time_to_go, dtype=torch.float32), torch.as_tensor(states, dtype=torch.float32)
    with torch.no_grad():
        logits = network.feasibility_logits(*tensors).double().numpy()
        costates = network.head_costates(*tensors).double().numpy()
    for native in (True, False):
        feasibility = FastMLP(network.feasibility_folded(), native)
        np.testing.assert_allclose(feasibility(time_to_go, states), logits, rtol=1e-4, atol=1e-5)
        for k, head in enumerate(network.costate_heads):
            folded = FastMLP(head.folded(), native)(time_to_go, states).reshape(200, 2, -1)
            np.testing.assert_allclose(folded, costates[:, k], rtol=1e-4, atol=1e-4 * np.abs(costates).max())
    function = BranchValueFunction(network)
    copy = pickle.loads(pickle.dumps(function))  # e.g. to vector-env or Ray workers
    for first, second in zip(function.value_and_costate(time_to_go, states), copy.value_and_costate(time_to_go,
                                                                                                       states)):
        np.testing.assert_array_equal(first, second)


def test_the_fast_path_equals_autograd_of_the_selected_head():
    network = untrained()
    states = sample_states(GAME, "xp", 64, np.random.default_rng(3))
    time_to_go = np.linspace(0.0, GAME.horizon, 64)
    values, costate = BranchValueFunction(network).value_and_costate(time_to_go, states)
    choice = network.selected(torch.as_tensor(time_to_go), torch.as_tensor(states)).numpy()
    for k, head in enumerate(network.heads):
        rows = choice == k
        if rows.any():
            expected_values, expected_costate = head.value_and_costate_torch(torch.as_tensor(time_to_go[rows]),
                                                                       torch.as_tensor(states[rows]))
            np.testing.assert_allclose(values[rows], expected_values.numpy(), rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(costate[rows], expected_costate.numpy(), rtol=1e-7, atol=1e-9)
    torch_values = network(torch.as_tensor(time_to_go), torch.as_tensor(states)).detach().numpy()
    np.testing.assert_allclose(values, torch_values, rtol=1e-9)


def test_branch_models_plug_into_value_policy_and_belief_agents(tmp_path):
    from controllers.branch import save
    from hjgames_env.games import TYPE_PAIRS

    policies = {}
    for pair in TYPE_PAIRS:
        game = make_game("intersection", types=pair)
        control = "costate" if pair == ("a", "na") else "gradient"  # both control sources in one belief agent
        path = save(tmp_path / f"{'_'.join(pair)}.pt", untrained(game, control), {"method": "branch"})
        policies[pair] = ValuePolicy.load(path, game)
    policy = policies[("a", "a")]
    assert policy.metadata["method"] == "branch"
    states = sample_states(GAME, "gt", 5, np.random.default_rng(4))
    controls = policy.controls(np.full(5, 3.0), states)
    assert controls.shape == (5, 2, 1) and np.all(controls >= -5.0) and np.all(controls <= 10.0)
    observation = np.concatenate([[3.0], states[0]])
    assert policy.act("player_0", observation).shape == (1,)
    agents = BeliefAgents(policies)
    agents.reset(("a", "na"), count=1, seed=0)
    assert agents.costates(np.array([3.0]), states[:1]).shape[:2] == (1, len(TYPE_PAIRS))
    with pytest.raises(ValueError, match="another game"):
        ValuePolicy.load(tmp_path / "a_a.pt", make_game("intersection", types=("na", "na")))


@pytest.fixture(scope="module")
def bvp_data(tmp_path_factory):
    """Two (na,na) states solved by the BVP (fast settings), with and without branches: ``{"plain", "branches"}``."""
    game = make_game("intersection", types=("na", "na"))
    states = sample_states(game, "gt", 2, np.random.default_rng(5))
    folder = tmp_path_factory.mktemp("bvp")
    return {"plain": generate(game, states, folder / "plain", FAST, workers=1, progress=False),
            "branches": generate(game, states, folder / "branches", dataclasses.replace(FAST, branches=True),
                                 workers=1, progress=False)}


def test_a_dataset_with_branches_round_trips_and_old_ones_still_load(tmp_path, bvp_data):
    game = make_game("intersection", types=("na", "na"))
    plain = Dataset.load(bvp_data["plain"])
    dataset = Dataset.load(bvp_data["branches"])
    branches = dataset.extras
    assert not plain.extras
    assert dataset.metadata["settings"]["branches"] is True
    assert branches["branch_x"].shape == (2, 2) + plain.x.shape[1:]
    np.testing.assert_array_equal(dataset.value, plain.value)  # the kept equilibrium is unchanged
    for row, label in enumerate(branches["interaction_class"]):
        assert branches["branch_converged"][row, label]
        np.testing.assert_allclose(branches["branch_value"][row, label], dataset.value[row])
        for k in np.flatnonzero(branches["branch_converged"][row]):  # a branch is its own class, cheapest kept
            assert game.interaction_class(dataset.t[row], branches["branch_x"][row, k]) == k
            assert branches["branch_value"][row, k, 0].sum() >= dataset.value[row, 0].sum() - 1e-6
    swapped = dataset.swapped()  # the same equilibria of the players-exchanged game: each branch in its class there
    for row, label in enumerate(swapped.extras["interaction_class"]):
        assert label == game.swapped_classes[branches["interaction_class"][row]]
        np.testing.assert_allclose(swapped.extras["branch_value"][row, label], swapped.value[row])
        for k in np.flatnonzero(swapped.extras["branch_converged"][row]):
            assert game.swapped().interaction_class(swapped.t[row], swapped.extras["branch_x"][row, k]) == k
    with pytest.raises(ValueError, match="hjgames data --branches"):
        BranchPoints(plain, game)
    from training.cli import main  # the command line end to end: train on the branches, evaluate on the plain set

    model = tmp_path / "branch.pt"
    assert main(["train", "--game", "intersection", "--types", "na,na", "--method", "branch", "--data",
                 str(bvp_data["branches"]), "--out", str(model), "--iterations", "4", "--batch-size", "8",
                 "--hidden", "8,8", "--quiet"]) == 0
    assert main(["evaluate", "--checkpoint", str(model), "--test-set", str(bvp_data["plain"]), "--out",
                 str(tmp_path / "report")]) == 0
    metrics = json.loads((tmp_path / "report" / "metrics.json").read_text())
    assert metrics["initial_value_mae"] >= 0 and metrics["n_states"] == 2


@pytest.mark.parametrize("first,second", list(itertools.product([15.0, 25.0], [15.0, 25.0])))
def test_who_passes_first_on_straight_runs(first, second):
    times = np.linspace(0.0, 3.0, 31)
    path = np.stack([15 + first * times, np.full(31, first), 15 + second * times, np.full(31, second)], -1)
    assert GAME.interaction_class(times, path) == (0 if first >= second else 1)


@pytest.mark.parametrize("offset", [1.0, -1.0])
def test_the_side_of_passage_on_the_narrow_road(offset):
    game = make_game("narrow_road")
    times = np.linspace(0.0, 3.0, 61)
    path = np.zeros((61, 8))
    path[:, 0] = path[:, 4] = 10.0 + 20.0 * times  # head-on: they meet at px1 = R - px2, i.e. t = 1.25 s
    path[:, 1], path[:, 5] = 3.0, 3.0 + offset * (1.0 - np.abs(times - 1.25) / 3.0)
    assert game.interaction_class(times, path) == (0 if offset > 0 else 1)


# --- the HL phase (residual_weight > 0) -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TwoClassLQ(ScalarLQ):
    """The scalar LQ game (known value) declaring two interaction classes, so that it has branch networks."""

    interaction_classes: ClassVar[tuple] = ("first", "second")


def logged_terms(trainer) -> dict[int, set]:
    """iteration -> the loss terms logged at it."""
    rows = np.genfromtxt(trainer.log_path, delimiter=",", names=True, dtype=None, encoding=None)
    terms: dict[int, set] = {}
    for iteration, term in zip(rows["iteration"], rows["term"]):
        terms.setdefault(int(iteration), set()).add(str(term))
    return terms


def test_residual_weight_zero_trains_only_the_old_terms_and_the_hl_fields_are_inert(tmp_path):
    dataset = jump_dataset(count=40)
    old = {"value_0", "costate_0", "value_1", "costate_1", "feasibility", "total"}
    settings = BranchSettings(iterations=6, batch_size=16, hidden=(8, 8), feasibility_hidden=(4,), log_every=1)
    assert (settings.residual_weight, settings.pretrain_iterations) == (0.0, 0)
    plain = fit(GAME, "branch", settings, tmp_path / "plain.pt", dataset, progress=False)
    assert plain.total == 6 and set(plain.last_terms) == old
    assert all(terms == old for terms in logged_terms(plain).values())
    other = dataclasses.replace(settings, boundary_weight=3.0, collocation_size=7, growth_fraction=0.1,
                                collocation_domain="xp", boundary_norm="l2")  # no effect without the residual
    fit(GAME, "branch", other, tmp_path / "other.pt", dataset, progress=False)
    for first, second in zip(ValuePolicy.load(tmp_path / "plain.pt").value_function.network.parameters(),
                             ValuePolicy.load(tmp_path / "other.pt").value_function.network.parameters()):
        assert torch.equal(first, second)  # same RNG stream and steps: the same weights, bit for bit
    hybrid = fit(GAME, "branch", dataclasses.replace(settings, residual_weight=0.01, pretrain_iterations=2),
                 tmp_path / "hybrid.pt", dataset, progress=False)
    phases = logged_terms(hybrid)
    assert hybrid.total == 8 and phases[1] == phases[2] == old
    assert phases[3] == phases[8] == old | {"residual_0", "boundary_0", "residual_1", "boundary_1"}


def test_the_initial_weight_adds_each_heads_supervised_loss_on_its_initial_states(tmp_path):
    from training.learning.methods.branch import BranchPoints

    dataset = jump_dataset(count=40)
    points = BranchPoints(dataset, GAME)
    for k, (time_to_go, state, value, costate) in enumerate(points.initial):
        rows = dataset.extras["branch_converged"][:, k].astype(bool)
        np.testing.assert_allclose(time_to_go.numpy(), GAME.horizon - dataset.t[0, 0])
        np.testing.assert_allclose(state.numpy(), dataset.extras["branch_x"][rows, k, 0], rtol=1e-6)
        np.testing.assert_allclose(value.numpy(), dataset.extras["branch_value"][rows, k, 0], rtol=1e-6)
    settings = BranchSettings(iterations=4, batch_size=16, hidden=(8, 8), feasibility_hidden=(4,), log_every=1,
                              initial_weight=2.0)
    trained = fit(GAME, "branch", settings, tmp_path / "initial.pt", dataset, progress=False)
    assert set(trained.last_terms) == {"value_0", "costate_0", "value_1", "costate_1", "feasibility", "total",
                                       "initial_value_0", "initial_costate_0", "initial_value_1",
                                       "initial_costate_1"}
    with pytest.raises(ValueError, match="initial_weight"):
        BranchSettings(initial_weight=-1.0)


def test_the_initial_batch_size_sizes_the_initial_state_minibatches_alone(tmp_path, monkeypatch):
    from training.learning.methods.branch import BranchPoints

    sizes = []
    sample_head = BranchPoints.sample_head

    def recording(self, k, count, generator, initial=False):
        sizes.append((initial, count))
        return sample_head(self, k, count, generator, initial)

    monkeypatch.setattr(BranchPoints, "sample_head", recording)
    settings = BranchSettings(iterations=2, batch_size=16, hidden=(8, 8), feasibility_hidden=(4,), initial_weight=1.0)
    for initial_batch_size, expected in [(None, 16), (5, 5)]:
        sizes.clear()
        fit(GAME, "branch", dataclasses.replace(settings, initial_batch_size=initial_batch_size),
            tmp_path / f"b{expected}.pt", jump_dataset(count=40), progress=False)
        assert sorted(set(sizes)) == [(False, 16), (True, expected)] and len(sizes) == 2 * 2 * 2  # steps x heads x 2
    with pytest.raises(ValueError, match="initial_batch_size"):
        BranchSettings(initial_batch_size=0)


@pytest.mark.parametrize("initial_costate_head_weight, expected", [(None, 2.0 * 0.5), (0.0, 0.0), (3.0, 3.0)])
def test_the_costate_heads_initial_term_is_weighted_c0p_by_default_c0_times_cp(tmp_path, initial_costate_head_weight,
                                                                             expected):
    settings = BranchSettings(iterations=2, batch_size=16, hidden=(8, 8), feasibility_hidden=(4,), log_every=1,
                              control="costate", initial_weight=2.0, costate_head_weight=0.5, costate_weight=0.3,
                              initial_costate_head_weight=initial_costate_head_weight)
    trained = fit(GAME, "branch", settings, tmp_path / "initial.pt", jump_dataset(count=40), progress=False)
    weights = {"value": 1.0, "costate": 0.3, "costate_head": 0.5, "initial_value": 2.0, "initial_costate": 0.6,
               "initial_costate_head": expected, "feasibility": 1.0}
    weights = {name: weight for name, weight in weights.items() if weight > 0}  # a zero-weighted term is skipped
    terms = {name: term for name, term in trained.last_terms.items() if name != "total"}
    assert {name.rsplit("_", 1)[0] for name in terms} == set(weights)
    total = sum(weights[name.rsplit("_", 1)[0]] * term for name, term in terms.items())
    assert trained.last_terms["total"] == pytest.approx(total, rel=1e-5)
    reference = fit(GAME, "branch", dataclasses.replace(settings, initial_costate_head_weight=7.0),
                    tmp_path / "reference.pt", jump_dataset(count=40), progress=False)
    for mine, theirs in zip(trained.modules["value"].heads, reference.modules["value"].heads):
        for name, tensor in mine.state_dict().items():  # C_0p moves the costate heads, never the value heads
            assert torch.equal(tensor, theirs.state_dict()[name])
    alone = dataclasses.replace(settings, initial_weight=0.0, initial_costate_head_weight=3.0)  # C_0p without C_0
    trained = fit(GAME, "branch", alone, tmp_path / "alone.pt", jump_dataset(count=40), progress=False)
    assert {"initial_costate_head_0", "initial_costate_head_1"} <= set(trained.last_terms)
    assert not any(name.startswith("initial_value") for name in trained.last_terms)
    with pytest.raises(ValueError, match="initial_costate_head_weight"):
        BranchSettings(initial_costate_head_weight=-1.0)


def test_the_control_term_counts_only_the_costate_components_the_controls_read():
    from training.learning.methods.branch import control_error

    state = torch.as_tensor(sample_states(GAME, "gt", 64, np.random.default_rng(0)), dtype=torch.float32)
    target = torch.zeros(64, 2, 4)  # lambda = 0: u* = (0, 0), inside the bounds [-5, 10]
    positions = target.clone()
    positions[:, :, [0, 2]] = torch.randn(64, 2, 2) * 100.0  # d-components: the controls do not read them
    assert float(control_error(GAME, state, positions, target)) == 0.0
    own = target.clone()
    own[:, 0, 1], own[:, 1, 3] = -3.0, 4.0  # own velocity components: u_1 = 3 / 2, u_2 = -4 / 2, by hand
    assert float(control_error(GAME, state, own, target)) == pytest.approx((1.5 + 2.0) / 2)
    beyond = target.clone()
    beyond[:, 0, 1] = -100.0  # u_1 = clip(50, -5, 10) = 10: the bound, then no further
    assert float(control_error(GAME, state, beyond, target)) == pytest.approx(10.0 / 2)


def test_the_control_head_weight_adds_the_costate_heads_control_term_on_trajectory_points(tmp_path):
    settings = BranchSettings(iterations=2, batch_size=16, hidden=(8, 8), feasibility_hidden=(4,), log_every=1,
                              control="costate", initial_weight=2.0, costate_head_weight=0.5, costate_weight=0.3,
                              control_head_weight=4.0)
    trained = fit(GAME, "branch", settings, tmp_path / "control.pt", jump_dataset(count=40), progress=False)
    weights = {"value": 1.0, "costate": 0.3, "costate_head": 0.5, "control_head": 4.0, "initial_value": 2.0,
               "initial_costate": 0.6, "initial_costate_head": 1.0, "feasibility": 1.0}
    terms = {name: term for name, term in trained.last_terms.items() if name != "total"}
    assert {name.rsplit("_", 1)[0] for name in terms} == set(weights)  # no initial-state control term
    total = sum(weights[name.rsplit("_", 1)[0]] * term for name, term in terms.items())
    assert trained.last_terms["total"] == pytest.approx(total, rel=1e-5)
    reference = fit(GAME, "branch", dataclasses.replace(settings, control_head_weight=0.0), tmp_path / "off.pt",
                    jump_dataset(count=40), progress=False)
    assert not any(name.startswith("control_head") for name in reference.last_terms)
    for mine, theirs in zip(trained.modules["value"].heads, reference.modules["value"].heads):
        for name, tensor in mine.state_dict().items():  # C_u moves the costate heads, never the value heads
            assert torch.equal(tensor, theirs.state_dict()[name])
    moved = [not torch.equal(mine.state_dict()[name], theirs.state_dict()[name])
             for mine, theirs in zip(trained.modules["value"].costate_heads, reference.modules["value"].costate_heads)
             for name in mine.state_dict()]
    assert any(moved)
    with pytest.raises(ValueError, match="control_head_weight"):
        BranchSettings(control_head_weight=1.0)  # the gradient control has no costate heads
    with pytest.raises(ValueError, match="control_head_weight"):
        BranchSettings(control="costate", control_head_weight=-1.0)


def test_collision_free_branches_drop_colliding_class_equilibria_and_label_them_infeasible():
    from training.learning.methods.branch import BranchPoints

    count, steps = 40, 4
    x0 = sample_states(GAME, "hj", count, np.random.default_rng(1))
    collides = np.stack([np.zeros(count, bool), x0[:, 0] > x0[:, 2] + 1.0], 1)  # class 1 collides at some states
    assert 0 < collides[:, 1].sum() < count
    dataset = jump_dataset(count, steps, collides=collides)
    exists = dataset.extras["branch_converged"].astype(bool)
    plain, free = BranchPoints(dataset, GAME), BranchPoints(dataset, GAME, collision_free=True)
    for k in range(2):
        assert len(plain.heads[k][0]) == exists[:, k].sum() * steps
        assert len(free.heads[k][0]) == (exists[:, k] & ~collides[:, k]).sum() * steps
        assert len(free.initial[k][0]) == (exists[:, k] & ~collides[:, k]).sum()
    initial_labels = free.feasibility[2][:count].numpy()  # every state has a class without collision: all kept
    np.testing.assert_array_equal(initial_labels, (exists & ~collides).astype(np.float32))
    np.testing.assert_array_equal(plain.feasibility[2][:count].numpy(), exists.astype(np.float32))
    with pytest.raises(ValueError, match="branch_collision"):
        BranchPoints(jump_dataset(count, steps), GAME, collision_free=True)


def test_the_near_share_of_a_minibatch_comes_from_the_points_nearest_the_collision_set():
    count, steps, size = 60, 4, 200
    dataset = jump_dataset(count, steps)
    uniform = BranchPoints(dataset, GAME)
    near = BranchPoints(dataset, GAME, near_share=0.3, near_fraction=0.25)
    for k in range(2):
        states = uniform.heads[k][1].numpy()
        margin = np.asarray(GAME.collision_margin(states))
        nearest = np.sort(margin)[math.ceil(0.25 * len(states)) - 1]  # brute force: the quarter's largest margin
        assert len(near.near[k]) == math.ceil(0.25 * len(states))
        np.testing.assert_array_equal(np.sort(margin[near.near[k].numpy()]), np.sort(margin)[:len(near.near[k])])
        batch = near.sample_head(k, size, torch.Generator().manual_seed(k))
        batch_margin = np.asarray(GAME.collision_margin(batch[1].numpy()))
        assert np.all(batch_margin[:60] <= nearest)  # round(0.3 * 200) points from the nearest quarter
        assert np.any(batch_margin[60:] > nearest)  # the rest from all points
        initial = near.sample_head(k, size, torch.Generator().manual_seed(k), initial=True)
        reference = uniform.sample_head(k, size, torch.Generator().manual_seed(k), initial=True)
        assert all(torch.equal(a, b) for a, b in zip(initial, reference))  # initial states: uniform as before
    assert near.sample_head(0, size, torch.Generator().manual_seed(0))[1].shape == (size, 4)
    index = torch.randint(len(uniform.heads[0][0]), (size,), generator=torch.Generator().manual_seed(3))
    drawn = uniform.sample_head(0, size, torch.Generator().manual_seed(3))  # near share 0: one uniform draw, as ever
    assert all(torch.equal(part, whole[index]) for part, whole in zip(drawn, uniform.heads[0]))
    for name, value in (("near_share", 1.5), ("near_share", -0.1), ("near_fraction", 0.0), ("near_fraction", 2.0)):
        with pytest.raises(ValueError, match=name):
            BranchSettings(**{name: value})


def test_colliding_heads_give_each_class_a_second_head_for_its_colliding_equilibria():
    count, steps = 40, 4
    x0 = sample_states(GAME, "hj", count, np.random.default_rng(1))
    collides = np.stack([x0[:, 0] > x0[:, 2] + 20.0, x0[:, 0] > x0[:, 2] + 1.0], 1)
    dataset = jump_dataset(count, steps, collides=collides)
    exists = dataset.extras["branch_converged"].astype(bool)
    assert 0 < (exists & collides)[:, 0].sum() < exists[:, 0].sum()  # class 0, the selected one, collides at some
    points = BranchPoints(dataset, GAME, colliding_heads=True)
    sides = np.concatenate([exists & ~collides, exists & collides], 1)  # heads 0, 1 clean; 2, 3 colliding
    for head in range(4):
        assert len(points.heads[head][0]) == sides[:, head].sum() * steps
        assert len(points.initial[head][0]) == sides[:, head].sum()
    colliding_value = dataset.extras["branch_value"][exists[:, 0] & collides[:, 0], 0, 0]
    np.testing.assert_array_equal(points.initial[2][2].numpy(), colliding_value.astype(np.float32))
    np.testing.assert_array_equal(points.feasibility[2][:count].numpy(), sides.astype(np.float32))
    selected = dataset.extras["interaction_class"]
    winners = selected + 2 * collides[np.arange(count), selected]  # the selected class's side
    expected = [(row, winners[row], other) for row in range(count) for other in range(4)
                if other != winners[row] and sides[row, other]]
    assert len(points.order[2]) == len(expected)
    assert points.order[2].tolist() == [winner for _, winner, _ in expected]
    assert points.order[3].tolist() == [loser for _, _, loser in expected]
    with pytest.raises(ValueError, match="colliding_heads needs the dataset's branch_collision"):
        BranchPoints(jump_dataset(count, steps), GAME, colliding_heads=True)
    with pytest.raises(ValueError, match="choose one"):
        BranchSettings(colliding_heads=True, collision_free_branches=True)


def test_a_colliding_head_holds_its_own_value_and_the_argmin_selects_it_where_the_bvp_does(tmp_path):
    """Class 0 collides where d1 > d2 + 30 and then costs 3 more per player (total 1016, class 1's 1020): the BVP
    selects class 0's colliding equilibrium there; its head (2) learns that value, and the model selects it."""
    count = 400
    x0 = sample_states(GAME, "hj", count, np.random.default_rng(1))
    collides = np.stack([x0[:, 0] > x0[:, 2] + 30.0, np.zeros(count, bool)], 1)
    dataset = jump_dataset(count, collides=collides, collision_cost=3.0)
    settings = dataclasses.replace(BranchSettings.tiny(), iterations=1000, batch_size=128, hidden=(16, 16),
                                   feasibility_hidden=(16,), learning_rate=1e-2, final_learning_rate=1e-3,
                                   colliding_heads=True, order_weight=1.0, order_margin=2.0)
    trainer = fit(GAME, "branch", settings, tmp_path / "colliding.pt", dataset, progress=False)
    assert {f"value_{k}" for k in range(3)} <= set(trainer.last_terms)  # class 1 never collides: head 3 is empty
    policy = ValuePolicy.load(tmp_path / "colliding.pt")
    network = policy.value_function.network
    assert network.colliding_heads and len(network.heads) == 4 and network.feasibility.layers[-1].out_features == 4
    probe = sample_states(GAME, "hj", 400, np.random.default_rng(2))
    gap = probe[:, 0] - probe[:, 2]
    tau = np.full(len(probe), GAME.horizon)
    clean, colliding = (gap > 5.0) & (gap < 25.0), gap > 35.0  # away from both lines
    head = policy.value_function.selected_head(tau, probe)
    assert np.mean(head[clean] == 0) > 0.95 and np.mean(head[colliding] == 2) > 0.95
    np.testing.assert_array_equal(policy.value_function.selected(tau, probe), head % 2)
    values, _ = policy.value_and_costate(tau, probe)
    assert np.median(np.abs(values[colliding] - [13.0, 1003.0])) < 2.0
    assert np.median(np.abs(values[clean] - [10.0, 1000.0])) < 2.0


def test_the_colliding_margin_is_added_to_colliding_candidates_and_stored_in_the_checkpoint(tmp_path):
    from controllers.branch import load, read, save

    torch.manual_seed(0)
    network = BranchValueNetwork(GAME, hidden=(8, 8), feasibility_hidden=(4,), value_scale=50.0,
                                 colliding_heads=True).double()
    with torch.no_grad():
        network.feasibility.layers[-1].weight.mul_(0.01)  # class 0 on its clean side, class 1 colliding, both
        network.feasibility.layers[-1].bias.copy_(torch.tensor([3.0, -3.0, -3.0, 3.0]))  # feasible everywhere
        network.heads[3].mlp.layers[-1].bias.add_(-0.1)  # totals of one order of magnitude
    states = sample_states(GAME, "xp", 256, np.random.default_rng(5))
    tau = np.linspace(0.1, GAME.horizon, 256)
    tensors = torch.as_tensor(tau), torch.as_tensor(states)
    with torch.no_grad():
        totals = network.head_values(*tensors).sum(-1).numpy()
        logits = network.feasibility_logits(*tensors).numpy()
    choices = {}
    middle = float(np.median(np.abs(totals[:, 0] - totals[:, 3])))  # a margin that flips some
    for margin in (0.0, middle, 1e6):
        brute = []
        for total, logit in zip(totals, logits):
            sides = [k if logit[k] >= logit[k + 2] else k + 2 for k in range(2)]
            allowed = [h for h in sides if logit[h] > 0.0] or sides
            brute.append(min(allowed, key=lambda h: total[h] + margin * (h >= 2)))
        network.colliding_margin = margin
        with torch.no_grad():
            assert network.selected_head(*tensors).numpy().tolist() == brute
        path = save(tmp_path / f"m{margin}.pt", network)
        assert read(path)["colliding_margin"] == margin and load(path, GAME).network.colliding_margin == margin
        assert load(path, GAME).selected_head(tau, states).tolist() == brute
        choices[margin] = brute
    assert choices[0.0] != choices[middle] != choices[1e6]  # the margin changes the selection here
    assert 3 in choices[0.0] and set(choices[1e6]) == {0}  # a large margin: the clean class always
    assert load(path, GAME, colliding_margin=0.0).selected_head(tau, states).tolist() == choices[0.0]  # override
    for bad in (-1.0, float("inf"), float("nan"), True):
        with pytest.raises(ValueError, match="finite cost >= 0"):
            BranchSettings(colliding_heads=True, colliding_margin=bad)
    with pytest.raises(ValueError, match="applies to models with colliding heads"):
        BranchSettings(colliding_margin=10.0)
    with pytest.raises(ValueError, match="applies to models with colliding heads"):
        BranchValueNetwork(GAME, colliding_margin=10.0)


def test_clean_controls_take_a_colliding_heads_costate_from_its_classes_clean_head(tmp_path):
    from controllers.branch import load, read, save

    torch.manual_seed(0)
    network = BranchValueNetwork(GAME, hidden=(8, 8), feasibility_hidden=(4,), value_scale=50.0, control="costate",
                                 colliding_heads=True).double()
    with torch.no_grad():  # class 0 on its clean side, class 1 on its colliding side, both feasible
        network.feasibility.layers[-1].weight.mul_(0.01)
        network.feasibility.layers[-1].bias.copy_(torch.tensor([3.0, -3.0, -3.0, 3.0]))
    states = sample_states(GAME, "xp", 128, np.random.default_rng(6))
    tau = np.linspace(0.1, GAME.horizon, 128)
    with torch.no_grad():  # shift head 3's totals onto head 0's median: each wins at some states
        totals = network.head_values(torch.as_tensor(tau), torch.as_tensor(states)).sum(-1).numpy()
        network.heads[3].mlp.layers[-1].bias.add_(float(np.median(totals[:, 0] - totals[:, 3])) / (2 * 50.0))
    own = load(save(tmp_path / "own.pt", network), GAME)
    network.clean_controls = True
    clean = load(save(tmp_path / "clean.pt", network), GAME)
    assert read(tmp_path / "clean.pt")["clean_controls"] and not own.network.clean_controls
    head = own.selected_head(tau, states)
    assert set(head) == {0, 3}
    own_values, own_costate = own.value_and_costate(tau, states)
    clean_values, clean_costate = clean.value_and_costate(tau, states)
    np.testing.assert_array_equal(clean_values, own_values)  # the values stay the selected head's
    with torch.no_grad():
        heads = network.head_costates(torch.as_tensor(tau), torch.as_tensor(states)).numpy()  # (B, 4, 2, n)
    rows = np.arange(len(states))
    np.testing.assert_allclose(own_costate, heads[rows, head], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(clean_costate, heads[rows, head % 2], rtol=1e-4, atol=1e-4)
    assert not np.allclose(clean_costate[head == 3], own_costate[head == 3])
    assert load(tmp_path / "clean.pt", GAME, clean_controls=False).network.clean_controls is False  # override
    with pytest.raises(ValueError, match="applies to models with colliding heads"):
        BranchSettings(clean_controls=True)


def test_candidate_heads_take_each_classes_side_by_the_larger_logit():
    from controllers.branch import candidate_heads

    logits = np.random.default_rng(0).normal(size=(300, 6))  # 3 classes, two sides each
    heads, best = candidate_heads(logits, 3)
    for row in range(300):
        for k in range(3):
            expected = k + 3 if logits[row, k + 3] > logits[row, k] else k
            assert heads[row, k] == expected and best[row, k] == logits[row, expected]
    torch_heads, torch_best = candidate_heads(torch.as_tensor(logits), 3)
    np.testing.assert_array_equal(torch_heads.numpy(), heads)
    np.testing.assert_array_equal(torch_best.numpy(), best)
    plain, same = candidate_heads(logits[:, :3], 3)  # one head per class: itself
    np.testing.assert_array_equal(plain, np.broadcast_to(np.arange(3), (300, 3)))
    np.testing.assert_array_equal(same, logits[:, :3])


def test_a_colliding_heads_checkpoint_round_trips_on_the_fast_path(tmp_path):
    from controllers.branch import load, save

    torch.manual_seed(0)
    network = BranchValueNetwork(GAME, hidden=(8, 8), feasibility_hidden=(4,), value_scale=50.0,
                                 control="costate", colliding_heads=True).double()
    assert len(network.heads) == len(network.costate_heads) == 4 and network.architecture["colliding_heads"]
    loaded = load(save(tmp_path / "colliding.pt", network), GAME)
    assert loaded.network.colliding_heads and len(loaded.heads) == 4
    states = sample_states(GAME, "xp", 256, np.random.default_rng(3))
    tau = np.linspace(0.1, GAME.horizon, 256)
    with torch.no_grad():
        for layer in network.feasibility.layers:  # logits that vary over the states: both sides, both classes
            layer.weight.mul_(6.0)
        for k, offset in enumerate((0.0, 0.5, 0.2, 0.4)):  # totals of one order of magnitude
            network.heads[k].mlp.layers[-1].bias.add_(offset)
        head = network.selected_head(torch.as_tensor(tau), torch.as_tensor(states)).numpy()
        expected = network(torch.as_tensor(tau), torch.as_tensor(states)).numpy()
        totals = network.head_values(torch.as_tensor(tau), torch.as_tensor(states)).sum(-1).numpy()
        logits = network.feasibility_logits(torch.as_tensor(tau), torch.as_tensor(states)).numpy()
    brute = []  # each class's side by the larger logit; the cheapest feasible class (all where none is)
    for total, logit in zip(totals, logits):
        sides = [k if logit[k] >= logit[k + 2] else k + 2 for k in range(2)]
        allowed = [h for h in sides if logit[h] > 0.0] or sides
        brute.append(min(allowed, key=lambda h: total[h]))
    np.testing.assert_array_equal(head, brute)
    assert len(set(brute)) >= 3  # the rule is exercised, not one head everywhere
    loaded = load(save(tmp_path / "colliding.pt", network), GAME)
    np.testing.assert_array_equal(loaded.selected_head(tau, states), head)
    np.testing.assert_array_equal(network.selected(torch.as_tensor(tau), torch.as_tensor(states)).numpy(), head % 2)
    values, _ = loaded.value_and_costate(tau, states)
    np.testing.assert_allclose(values, expected, rtol=1e-4, atol=1e-3)


def test_feasibility_weights_are_the_detached_probabilities_over_their_mean():
    network = untrained()
    states = torch.as_tensor(sample_states(GAME, "hj", 32, np.random.default_rng(6)))
    time_to_go = torch.linspace(0.0, GAME.horizon, 32, dtype=torch.float64)
    weights = feasibility_weights(network, time_to_go, states)
    probability = torch.sigmoid(network.feasibility_logits(time_to_go, states))
    assert weights.shape == (32, 2) and not weights.requires_grad
    torch.testing.assert_close(weights.mean(0), torch.ones(2, dtype=torch.float64))
    torch.testing.assert_close(weights, probability.detach() / probability.detach().mean(0))


def test_a_head_solving_the_hji_pde_has_zero_weighted_residual_and_boundary_loss():
    game = TwoClassLQ()
    torch.manual_seed(0)
    network = BranchValueNetwork(game, hidden=(8, 8), feasibility_hidden=(4,)).double()
    network.heads[1] = ExactValue(game)  # V_i = P(tau) y_i^2 solves dV_i/dtau = H_i exactly
    generator = torch.Generator().manual_seed(0)
    time_to_go = torch.rand(64, generator=generator, dtype=torch.float64) * game.horizon
    state = (torch.rand(64, 2, generator=generator, dtype=torch.float64) - 0.5) * 4
    terms = residual_terms(game, network, time_to_go, state)
    assert set(terms) == {"residual_0", "boundary_0", "residual_1", "boundary_1"}
    assert terms["residual_1"] < 1e-10 and terms["boundary_1"] < 1e-12
    assert terms["residual_0"] > 1e-3  # the untrained head does not solve it


def test_the_weighted_residual_is_the_weighted_mean_of_the_hand_computed_residual():
    """V_i = P(-tau) y_i^2 (time run backwards): dV_i/dtau = -(1 - P^2) y_i^2 and H_i = (1 - P^2) y_i^2 at the
    minimising u_i = -P y_i, so r_i = -2 (1 - P(-tau)^2) y_i^2."""
    game = ScalarLQ()
    time_to_go = torch.tensor([0.1, 0.5, 0.9], dtype=torch.float64)
    state = torch.tensor([[1.0, -0.5], [0.3, 2.0], [-1.5, 0.2]], dtype=torch.float64)
    weight = torch.tensor([0.5, 2.0, 0.5], dtype=torch.float64)
    riccati = game.riccati(-time_to_go)
    by_hand = (-2.0 * (1.0 - riccati**2)[:, None] * state**2).abs()
    expected = sum(float(weight[b]) * float(by_hand[b].mean()) for b in range(3)) / 3
    result = weighted_residual(game, ExactValue(game, sign=-1.0), time_to_go, state, weight)
    assert abs(float(result.detach()) - expected) < 1e-10 and expected > 0.1


def test_the_hl_phase_from_a_branch_checkpoint_on_the_command_line(tmp_path, bvp_data):
    from controllers.branch import read
    from training.cli import main

    common = ["train", "--game", "intersection", "--types", "na,na", "--data", str(bvp_data["branches"]),
              "--batch-size", "8", "--hidden", "8,8", "--feasibility-hidden", "8", "--quiet"]
    assert main([*common, "--method", "branch", "--out", str(tmp_path / "sl.pt"), "--iterations", "4"]) == 0
    still = ["--learning-rate", "1e-12", "--final-learning-rate", "1e-12"]  # steps that move nothing: init kept
    assert main([*common, "--method", "branch", "--out", str(tmp_path / "hl.pt"), "--init", str(tmp_path / "sl.pt"),
                 "--pretrain-iterations", "0", "--iterations", "4", "--residual-weight", "0.01",
                 "--collocation-size", "16", *still]) == 0
    started, reference = read(tmp_path / "hl.pt"), read(tmp_path / "sl.pt")
    assert started["metadata"]["init"]["path"] == str(tmp_path / "sl.pt")
    assert started["metadata"]["settings"]["residual_weight"] == 0.01 and started["metadata"]["completed"]
    for part, name in [(started["feasibility"], reference["feasibility"])] + list(zip(started["heads"],
                                                                                          reference["heads"])):
        for key, tensor in part["state_dict"].items():
            torch.testing.assert_close(tensor, name["state_dict"][key], atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="architecture"):  # another head width: refused, not loaded
        fit(make_game("intersection", types=("na", "na")), "branch",
            dataclasses.replace(BranchSettings.tiny(), hidden=(16, 16), feasibility_hidden=(8,)), tmp_path / "x.pt",
            Dataset.load(bvp_data["branches"]), progress=False, init=str(tmp_path / "sl.pt"))
    with pytest.raises(ValueError, match="only --method branch"):  # a branch checkpoint into a smooth run
        fit(make_game("intersection", types=("na", "na")), "hl", dataclasses.replace(
            METHODS["hl"].SETTINGS.tiny(), hidden=(8, 8)), tmp_path / "y.pt", Dataset.load(bvp_data["plain"]),
            progress=False, init=str(tmp_path / "sl.pt"))


def test_the_selection_report_splits_the_initial_error_by_the_selected_class(bvp_data):
    """A stand-in value function: exact values plus 10 at the initial state of the one state it sends to the wrong
    class, plus 2 at every later point."""
    from training.experiments.branch_diagnostics import selection_report

    dataset = Dataset.load(bvp_data["plain"])
    game = make_game("intersection", types=("na", "na"))
    kept = dataset.converged.astype(bool) & ~dataset.collision.astype(bool)
    x, values = dataset.x[kept], dataset.value[kept]
    truth = game.interaction_class(dataset.t[0] if dataset.t.ndim > 1 else dataset.t, x)
    assert len(x) == 2

    class StandIn:
        def selected(self, time_to_go, state):
            return np.where(np.arange(len(state)) == 0, 1 - truth, truth)

        def value_and_costate(self, time_to_go, state):
            exact = values.reshape(-1, 2)
            offset = np.where(np.isclose(time_to_go, game.horizon), 0.0, 2.0)
            offset[0] = 10.0  # state 0 at tau = T: the wrong class
            return exact + offset[:, None], np.zeros(state.shape[:1] + (2, state.shape[1]))

    report = selection_report(StandIn(), dataset)
    assert (report.states, report.wrong) == (2, 1)
    assert (report.initial_mae, report.right_mae, report.wrong_mae, report.wrong_share) == (5.0, 0.0, 10.0, 1.0)
    np.testing.assert_allclose(report.mae_by_time[1:], 2.0)


def test_the_switch_report_counts_the_argmins_class_changes_along_the_rollouts(bvp_data):
    """A stand-in policy (zero controls) whose argmin changes class once, at tau = T / 2 (``changes`` 1), or never."""
    from types import SimpleNamespace

    from training.experiments.branch_diagnostics import switch_report

    dataset = Dataset.load(bvp_data["plain"])
    game = make_game("intersection", types=("na", "na"))

    class StandIn:
        def __init__(self, changes: int):
            self.game = game
            self.value_function = SimpleNamespace(
                selected=lambda time_to_go, state: changes * (time_to_go < game.horizon / 2).astype(int))

        def controls(self, time_to_go, state):
            return np.zeros((len(state), 2, 1))

        def value_and_costate(self, time_to_go, state):
            return np.zeros((len(state), 2)), np.zeros((len(state), 2, state.shape[1]))

    for changes in (0, 1):
        report = switch_report(StandIn(changes), dataset)
        assert report.colliding + report.passing == 2  # both states' equilibria are collision-free
        assert report.colliding == 1 and len(report.colliding_states) == 1  # zero controls: one rollout collides
        assert report.equilibrium_margins[0] > 0 > report.rollout_margins[0]  # where the equilibrium passes
        assert report.state_switches.tolist() == [changes] and len(report.free_margins) == 2
        assert report.equilibrium_margins[0] in report.free_margins
        for mean, share, count in ((report.colliding_switches, report.colliding_switching, report.colliding),
                                   (report.passing_switches, report.passing_switching, report.passing)):
            assert (mean, share) == ((float(changes), float(changes)) if count else (pytest.approx(np.nan,
                                                                                                    nan_ok=True),) * 2)


def test_the_least_margin_finds_a_closest_approach_between_the_stored_points():
    """Drone 1 flies straight through x = 2.5 under drone 2 (held at (2.5, 2.5, 1) globally): the margin at the two
    stored ends is large, the sampled midpoint's is the closest approach's, |dz| - eta; at 1 sample it is the ends'."""
    from training.experiments.branch_diagnostics import least_margin

    game = make_game("two_drones")
    first, second = np.zeros((2, 12)), np.zeros((2, 12))
    first[:, 6:9] = second[:, 6:9] = (2.5, 2.5, 1.0)  # drone 2 at global (5 - 2.5, 5 - 2.5, 1)
    first[:, 0:3], second[:, 0:3] = (0.5, 2.5, 0.0), (4.5, 2.5, 0.0)
    states = np.stack([first, second], axis=1)  # (1, 2, 12): one trajectory of two points
    ends = float(np.asarray(game.collision_margin(states)).min())
    assert least_margin(game, states, samples=20)[0] == pytest.approx(1.0 - game.threshold)
    assert least_margin(game, states, samples=1)[0] == pytest.approx(ends) and ends > 1.0


def test_the_branch_data_report_counts_head_errors_and_absent_classes_that_win_by_hand():
    """Three states by hand: class 0 clean at 0 and 1, absent at 2; class 1 colliding at 0, absent at 1, clean at 2.
    Absent class 1 at state 1 is feasible and cheaper than the BVP's selection: one undercut; with colliding heads
    whose colliding candidate wins there, the margin lifts it above the selection."""
    from types import SimpleNamespace

    from training.experiments.branch_diagnostics import branch_data_report

    totals = np.array([[10.0, 30.0], [20.0, 0.0], [0.0, 40.0]])  # the BVP's (B, C) totals where converged
    dataset = SimpleNamespace(extras={
        "branch_converged": np.array([[True, True], [True, False], [False, True]]),
        "branch_collision": np.array([[False, True], [False, False], [False, False]]),
        "branch_value": np.repeat(totals[:, :, None, None] / 2, 2, axis=-1)})
    predicted = np.array([[12.0, 25.0], [19.0, 5.0], [50.0, 41.0]])
    logits = np.array([[2.0, 2.0], [2.0, 1.0], [-3.0, 2.0]])
    report = branch_data_report(np.repeat(predicted[..., None] / 2, 2, -1), logits, 0.0, 0.0, dataset)
    np.testing.assert_array_equal(report.clean, [2, 1])
    np.testing.assert_allclose(report.clean_bias, [0.5, 1.0])
    np.testing.assert_allclose(report.clean_mae, [1.5, 1.0])
    np.testing.assert_array_equal(report.colliding, [0, 1])
    assert np.isnan(report.colliding_bias[0]) and report.colliding_bias[1] == -5.0
    np.testing.assert_array_equal(report.absent, [1, 1])
    np.testing.assert_array_equal(report.absent_feasible, [0, 1])
    np.testing.assert_array_equal(report.undercuts, [0, 1])
    # colliding heads (H = 4): class 1's colliding side is head 3, which holds state 0's colliding equilibrium
    wide = np.concatenate([predicted, predicted + np.array([0.0, 4.0])], 1)  # head 3 at state 0: 29, error -1
    wide_logits = np.concatenate([logits, np.array([[-5.0, 3.0], [-5.0, 3.0], [-5.0, -5.0]])], 1)
    report = branch_data_report(np.repeat(wide[..., None] / 2, 2, -1), wide_logits, 0.0, 400.0, dataset)
    assert report.colliding_bias[1] == -1.0
    np.testing.assert_array_equal(report.absent_feasible, [0, 1])
    np.testing.assert_array_equal(report.undercuts, [0, 0])  # 9 + 400 > 20


def test_the_feasibility_threshold_decides_which_classes_compete_and_is_stored_in_the_checkpoint(tmp_path):
    from controllers.branch import load, logit, read, save

    network = untrained()
    with torch.no_grad():
        network.feasibility.layers[-1].bias.copy_(torch.tensor([0.5, -2.0]))  # logits around both thresholds
    states = sample_states(GAME, "xp", 256, np.random.default_rng(4))
    time_to_go = np.linspace(0.0, GAME.horizon, 256)
    tensors = torch.as_tensor(time_to_go), torch.as_tensor(states)
    logits = network.feasibility_logits(*tensors).detach().numpy()
    totals = network.head_values(*tensors).sum(-1).detach().numpy()
    choices = {}
    for threshold in (0.5, 0.2, 0.05):
        path = tmp_path / f"p{threshold}.pt"
        network.feasibility_threshold = threshold
        expected = select_branch(totals, logits > np.log(threshold / (1 - threshold)))
        assert np.array_equal(network.selected(*tensors).numpy(), expected)
        loaded = load(save(path, network), GAME)
        assert loaded.network.feasibility_threshold == threshold == read(path)["feasibility"]["threshold"]
        assert np.array_equal(loaded.feasible(time_to_go, states), logits > logit(threshold))
        assert np.array_equal(loaded.selected(time_to_go, states), expected)
        choices[threshold] = expected
    assert not np.array_equal(choices[0.5], choices[0.05])  # the threshold changes the selection here
    assert load(path, GAME, feasibility_threshold=0.5).network.feasibility_threshold == 0.5  # override
    old = read(path)
    del old["feasibility"]["threshold"]  # a checkpoint written before thresholds existed
    torch.save(old, tmp_path / "old.pt")
    assert load(tmp_path / "old.pt", GAME).network.feasibility_threshold == 0.5
    for bad in (0.0, 1.0, -0.1, 1.5, True, float("nan")):
        with pytest.raises(ValueError, match="strictly between 0 and 1"):
            BranchValueNetwork(GAME, feasibility_threshold=bad)
        with pytest.raises(ValueError, match="--feasibility-threshold"):
            BranchSettings(feasibility_threshold=bad)


def test_a_resume_may_change_the_feasibility_threshold_and_evaluate_overrides_it(tmp_path, bvp_data):
    from controllers.branch import read
    from training.cli import main

    model = tmp_path / "branch.pt"
    common = ["train", "--game", "intersection", "--types", "na,na", "--method", "branch", "--data",
              str(bvp_data["branches"]), "--out", str(model), "--iterations", "4", "--batch-size", "8",
              "--hidden", "8,8", "--quiet"]
    assert main([*common, "--feasibility-threshold", "0.2"]) == 0
    first = read(model)
    assert first["feasibility"]["threshold"] == 0.2
    assert main([*common, "--resume", "--feasibility-threshold", "0.1"]) == 0  # re-exports, learns nothing new
    second = read(model)
    assert second["feasibility"]["threshold"] == 0.1 and second["metadata"]["iteration"] == 4
    for key, tensor in first["heads"][0]["state_dict"].items():
        assert torch.equal(tensor, second["heads"][0]["state_dict"][key])
    evaluate = ["evaluate", "--test-set", str(bvp_data["plain"]), "--no-plots"]
    assert main([*evaluate, "--checkpoint", str(model), "--out", str(tmp_path / "e"),
                 "--feasibility-threshold", "0.3"]) == 0
    assert json.loads((tmp_path / "e" / "metrics.json").read_text())["feasibility_threshold"] == 0.3
    assert main([*evaluate, "--checkpoint", str(model), "--out", str(tmp_path / "s"), "--swap-players"]) == 0
    swapped = json.loads((tmp_path / "s" / "metrics.json").read_text())
    from training.experiments.evaluation import evaluate as evaluate_policy

    expected = evaluate_policy(ValuePolicy.load(model), Dataset.load(bvp_data["plain"]).swapped()).metrics
    assert swapped["swap_players"] and swapped["value_mae"] == pytest.approx(expected["value_mae"], rel=1e-12)
    smooth = tmp_path / "sl.pt"
    assert main(["train", "--game", "intersection", "--types", "na,na", "--method", "sl", "--data",
                 str(bvp_data["plain"]), "--out", str(smooth), "--iterations", "2", "--batch-size", "8",
                 "--hidden", "8,8", "--quiet"]) == 0
    with pytest.raises(ValueError, match="applies to branch checkpoints"):
        main([*evaluate, "--checkpoint", str(smooth), "--out", str(tmp_path / "f"), "--feasibility-threshold", "0.3"])
    assert ValuePolicy.load(model, feasibility_threshold=0.25).value_function.network.feasibility_threshold == 0.25
    colliding = tmp_path / "colliding.pt"
    options = [*common[:9], "--out", str(colliding), *common[11:], "--colliding-heads", "true"]
    assert main([*options, "--colliding-margin", "50"]) == 0
    assert read(colliding)["colliding_margin"] == 50.0 and len(read(colliding)["heads"]) == 4
    assert main([*options, "--resume", "--colliding-margin", "100"]) == 0  # re-exports with the new margin
    assert read(colliding)["colliding_margin"] == 100.0
    assert main([*evaluate, "--checkpoint", str(colliding), "--out", str(tmp_path / "m"),
                 "--colliding-margin", "0"]) == 0
    assert json.loads((tmp_path / "m" / "metrics.json").read_text())["colliding_margin"] == 0.0
    assert main([*options, "--resume", "--clean-controls", "true"]) == 0
    assert read(colliding)["clean_controls"] is True
    assert main([*evaluate, "--checkpoint", str(colliding), "--out", str(tmp_path / "c"),
                 "--clean-controls", "false"]) == 0
    assert json.loads((tmp_path / "c" / "metrics.json").read_text())["clean_controls"] is False
    with pytest.raises(ValueError, match="applies to models with colliding heads"):
        ValuePolicy.load(model, colliding_margin=10.0)
    copied = tmp_path / "copied"  # results/branch_seeds.sh FROM=: a finished run copied, resumed with a hysteresis
    copied.mkdir()
    for name in ("branch.pt", "branch.pt.train.pt", "branch.csv"):
        (copied / name).write_bytes((tmp_path / name).read_bytes())
    assert main([*common[:9], "--out", str(copied / "branch.pt"), *common[11:], "--resume", "--hysteresis",
                 "inf"]) == 0
    assert read(copied / "branch.pt")["hysteresis"] == math.inf and read(model).get("hysteresis") == 0.0
    assert main([*evaluate, "--checkpoint", str(copied / "branch.pt"), "--out", str(tmp_path / "h"),
                 "--hysteresis", "2"]) == 0
    assert json.loads((tmp_path / "h" / "metrics.json").read_text())["hysteresis"] == 2.0


def test_absent_pairs_are_the_selected_trajectorys_points_against_each_class_without_an_equilibrium():
    count, steps = 40, 4
    dataset = jump_dataset(count, steps)
    points = BranchPoints(dataset, GAME)
    exists = dataset.extras["branch_converged"].astype(bool)
    rows = np.flatnonzero(~exists[:, 0])  # class 0 absent there; class 1, selected, exists everywhere
    assert 0 < len(rows) < count
    time_to_go, state, total, absent = points.absent
    assert len(absent) == len(rows) * steps and set(absent.tolist()) == {0}
    np.testing.assert_array_equal(state.numpy(), dataset.extras["branch_x"][rows, 1].reshape(-1, 4).astype(np.float32))
    expected_time = np.tile(GAME.horizon - dataset.t[0], len(rows)).astype(np.float32)
    np.testing.assert_array_equal(time_to_go.numpy(), expected_time)
    assert np.all(total.numpy() == 1020.0)
    everywhere = jump_dataset(count, steps)
    everywhere.extras["branch_converged"][:] = True
    everywhere.extras["branch_x"][:, 0] = everywhere.extras["branch_x"][:, 1]
    everywhere.extras["branch_value"][:, 0] = [10.0, 1000.0]
    assert BranchPoints(everywhere, GAME).absent is None
    assert points.sample_absent(8, torch.Generator().manual_seed(0))[0].shape == (8,)


@pytest.mark.parametrize("absent_weight", [0.0, 1.0])
def test_the_absent_hinge_keeps_an_absent_classs_head_above_the_selection(tmp_path, absent_weight):
    """Class 0 (total 1010) exists where d1 > d2 alone, class 1 (1020) everywhere, and every class counts feasible
    (untrained feasibility, threshold 1e-6): head 0 extrapolates 1010 to d1 < d2 and wins the argmin there, unless the
    hinge lifts it above the selected 1020 where class 0 is absent."""
    settings = dataclasses.replace(BranchSettings.tiny(), iterations=600, batch_size=128, hidden=(16, 16),
                                   feasibility_hidden=(16,), learning_rate=1e-2, final_learning_rate=1e-3,
                                   feasibility_weight=0.0, feasibility_threshold=1e-6, absent_weight=absent_weight,
                                   absent_margin=5.0)
    trainer = fit(GAME, "branch", settings, tmp_path / "absent.pt", jump_dataset(), progress=False)
    assert ("absent" in trainer.last_terms) == (absent_weight > 0)
    function = ValuePolicy.load(tmp_path / "absent.pt").value_function
    probe = sample_states(GAME, "hj", 400, np.random.default_rng(2))
    tau = np.full(len(probe), GAME.horizon)
    absent = probe[:, 0] < probe[:, 2] - 5.0
    right = np.mean(function.selected(tau, probe)[absent] == 1)
    if absent_weight:
        assert right > 0.95
    else:
        assert right < 0.2  # the failure the hinge removes


def test_keep_previous_is_the_brute_force_rule():
    from controllers.branch import keep_previous

    generator = np.random.default_rng(7)
    totals = generator.normal(size=(400, 3)) * 10
    feasible = generator.random((400, 3)) < 0.6
    previous = generator.integers(-1, 3, 400)
    choice = select_branch(totals, feasible)
    for hysteresis in (0.0, 5.0, np.inf):
        expected = []
        for row, allowed, before, chosen in zip(totals, feasible, previous, choice):
            allowed = allowed if allowed.any() else np.ones(3, bool)
            keep = before >= 0 and allowed[before] and row[before] <= row[chosen] + hysteresis
            expected.append(before if keep else chosen)
        assert keep_previous(choice, totals, feasible, previous, hysteresis).tolist() == expected
    assert np.mean(keep_previous(choice, totals, feasible, previous, np.inf) != choice) > 0.2  # the rule bites


def test_the_selection_memory_starts_afresh_on_a_rising_time_to_go_another_batch_or_reset():
    from controllers.branch import SelectionMemory

    memory = SelectionMemory()
    assert memory.previous(np.array([3.0, 3.0])).tolist() == [-1, -1]
    memory.remember(np.array([3.0, 2.0]), np.array([1, 0]))
    assert memory.previous(np.array([2.9, 2.0])).tolist() == [1, 0]  # time goes on (or stays: another agent)
    assert memory.previous(np.array([2.9, 3.0])).tolist() == [1, -1]  # row 1 started a new episode
    assert memory.previous(np.array([2.0])).tolist() == [-1]
    memory.reset()
    assert memory.previous(np.array([2.9, 2.0])).tolist() == [-1, -1]


def flipping(game=GAME) -> tuple[BranchValueNetwork, np.ndarray, np.ndarray]:
    """An untrained branch model with every class feasible, whose argmin selects class 0 at ``first`` (1, n) and
    class 1 at ``second`` (1, n), both at time to go 2: ``(network, first, second)``."""
    network = untrained(game)
    with torch.no_grad():
        network.feasibility.layers[-1].bias.fill_(10.0)  # every class feasible
    states = sample_states(game, "xp", 256, np.random.default_rng(8))
    tau = np.full(len(states), 2.0)
    with torch.no_grad():  # shift head 0 so that each class wins at about half of the states
        totals = network.head_values(torch.as_tensor(tau), torch.as_tensor(states)).sum(-1).numpy()
        network.heads[0].mlp.layers[-1].bias.add_(np.median(totals[:, 1] - totals[:, 0]) / (2 * 50.0))
    choice = BranchValueFunction(network).selected(tau, states)
    first, second = states[choice == 0][:1], states[choice == 1][:1]
    assert len(first) and len(second)
    return network, first, second


def head_costate(network: BranchValueNetwork, k: int, time: float, state: np.ndarray) -> np.ndarray:
    """Head k's costate dV_k/dx ``(1, 2, n)`` at one state (1, n)."""
    return network.heads[k].value_and_costate_torch(torch.as_tensor([time]), torch.as_tensor(state))[1].detach().numpy()


def test_hysteresis_keeps_a_closed_loops_class_and_leaves_values_asked_directly_the_argmins(tmp_path):
    from controllers.branch import load, save

    network, first, second = flipping()  # the argmin selects class 0 at first, class 1 at second
    head_controls = lambda k, time, state: GAME.optimal_control(  # noqa: E731 - class k's controls
        state, head_costate(network, k, time, state))
    for hysteresis, kept in ((0.0, 1), (np.inf, 0)):
        network.hysteresis = hysteresis
        policy = ValuePolicy(network)
        policy.controls(np.array([2.0]), first)
        np.testing.assert_allclose(policy.controls(np.array([2.0]), second), head_controls(kept, 2.0, second))
        values, _ = policy.value_and_costate(np.array([2.0]), second)  # a value query is the argmin's
        expected = network.heads[1](torch.tensor([2.0]), torch.as_tensor(second)).detach()
        np.testing.assert_allclose(values, expected, rtol=1e-5)
        policy.controls(np.array([2.0]), first)
        np.testing.assert_allclose(policy.reset().controls(np.array([2.0]), second), head_controls(1, 2.0, second))
        policy.controls(np.array([2.0]), first)
        later = BranchValueFunction(network).selected(np.array([2.5]), second)[0]  # a new episode: the argmin's
        np.testing.assert_allclose(policy.controls(np.array([2.5]), second), head_controls(later, 2.5, second))
    network.hysteresis = 3.0
    path = save(tmp_path / "hysteresis.pt", network, {"method": "branch"})
    assert load(path, GAME).network.hysteresis == 3.0 and load(path, GAME, hysteresis=0.5).network.hysteresis == 0.5
    assert ValuePolicy.load(path, hysteresis=np.inf).value_function.network.hysteresis == np.inf
    with pytest.raises(ValueError, match="hysteresis"):
        BranchSettings(hysteresis=-1.0)
    with pytest.raises(ValueError, match="hysteresis"):
        BranchValueNetwork(GAME, hysteresis=float("nan"))


def test_belief_agents_keep_a_branch_models_class_for_its_hysteresis_and_forget_it_on_reset():
    from hjgames_env.games import TYPE_PAIRS

    network, first, second = flipping()  # (a, a): the argmin selects class 0 at first, class 1 at second
    index = TYPE_PAIRS.index(("a", "a"))
    for hysteresis, kept in ((0.0, 1), (np.inf, 0)):
        network.hysteresis = hysteresis
        others = {pair: untrained(make_game("intersection", types=pair)) for pair in TYPE_PAIRS if pair != ("a", "a")}
        agents = BeliefAgents({("a", "a"): network, **others})
        agents.reset(("a", "a"), count=1, seed=0)
        agents(np.array([2.0]), first)
        np.testing.assert_allclose(agents.costates(np.array([2.0]), second)[:, index],
                                   head_costate(network, kept, 2.0, second), rtol=1e-6)
        agents.reset(("a", "a"), count=1, seed=0)  # a new game: the argmin's class
        np.testing.assert_allclose(agents.costates(np.array([2.0]), second)[:, index],
                                   head_costate(network, 1, 2.0, second), rtol=1e-6)
