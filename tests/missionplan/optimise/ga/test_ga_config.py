import pytest

from missionplan.errors import ConfigError
from missionplan.optimise.ga import GAConfig


def test_ga_config__defaults_are_paper_baseline():
    c = GAConfig()
    assert (c.population, c.generations, c.ier, c.ger, c.tournament, c.rule_based_share) == (250, 500, 0.75, 0.1, 25, 0.5)
    assert c.initial_length == "auto"
    assert c.mutation_cumulative == pytest.approx((1 / 3, 2 / 3))


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"population": 1}, "population"),
        ({"population": 2.5}, "population"),
        ({"population": True}, "population"),
        ({"generations": 0}, "generations"),
        ({"ier": 1.5}, "ier"),
        ({"ger": -0.1}, "ger"),
        ({"ger": float("nan")}, "ger"),
        ({"tournament": 0}, "tournament"),
        ({"tournament": 251}, "tournament"),
        ({"rule_based_share": 2.0}, "rule_based_share"),
        ({"elitism": 250}, "elitism"),
        ({"elitism": -1}, "elitism"),
        ({"initial_length": 0}, "initial_length"),
        ({"initial_length": "long"}, "initial_length"),
        ({"initial_length": 3000}, "initial_length"),
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": float("inf")}, "alpha"),
        ({"max_path_nodes": 1}, "max_path_nodes"),
        ({"mutation_add": -1.0}, "mutation_add"),
        ({"mutation_change": 0.0, "mutation_add": 0.0, "mutation_delete": 0.0}, "mutation_change"),
        ({"random_walk_start": "home"}, "random_walk_start"),
    ],
)
def test_ga_config__bad_value_names_key(kwargs, key):
    with pytest.raises(ConfigError, match=rf"optimizer\.ga\.{key}"):
        GAConfig(**kwargs)


def test_ga_config__from_dict_unknown_key():
    with pytest.raises(ConfigError, match=r"unknown key.*optimizer\.ga.*populaton"):
        GAConfig.from_dict({"populaton": 10})


def test_ga_config__from_dict_round_trip():
    c = GAConfig.from_dict({"population": 10, "tournament": 3, "initial_length": "AUTO", "random_walk_start": "Takeoff"})
    assert c.initial_length == "auto" and c.random_walk_start == "takeoff"
    assert GAConfig.from_dict(c.to_dict()) == c
