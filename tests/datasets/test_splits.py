import pytest

from windowcount.datasets.splits import hash_split


def names(n):
    return [f"f{k:03d}" for k in range(n)]


def test_split_is_deterministic_disjoint_and_complete():
    ns = names(50)
    parts = {s: hash_split(ns, s, seed=0) for s in ("train", "val", "test")}
    assert [len(parts[s]) for s in ("train", "val", "test")] == [35, 5, 10]
    assert set(parts["train"]) | set(parts["val"]) | set(parts["test"]) == set(ns)
    assert not set(parts["train"]) & set(parts["val"]) and not set(parts["train"]) & set(parts["test"])
    assert not set(parts["val"]) & set(parts["test"])
    # Same result on another call and for another listing order.
    assert hash_split(list(reversed(ns)), "train", seed=0) == parts["train"]
    assert hash_split(ns, "all") == sorted(ns)


def test_seed_changes_the_split_and_fractions_are_honoured():
    ns = names(40)
    assert hash_split(ns, "train", seed=0) != hash_split(ns, "train", seed=1)
    fr = {"train": 0.5, "val": 0.25, "test": 0.25}
    assert len(hash_split(ns, "val", fr)) == 10
    assert len(hash_split(ns, "test", {"train": 0.9, "val": 0.1})) == 0


@pytest.mark.parametrize("bad", [{"train": 0.8, "val": 0.3, "test": 0.1}, {"train": -0.1, "val": 0.6, "test": 0.5}])
def test_bad_fractions_raise(bad):
    with pytest.raises(ValueError, match="fractions"):
        hash_split(names(5), "train", bad)


def test_unknown_split_raises():
    with pytest.raises(ValueError, match="train\\|val\\|test\\|all"):
        hash_split(names(5), "trainval")
