import random
import re

from windowcount.natural_sort import natural_key


def test_numbers_sort_by_value_and_case_is_ignored():
    names = ["frame_10.png", "Frame_9.png", "frame_100.png", "frame_009a.png", "a.png"]
    assert sorted(names, key=natural_key) == ["a.png", "Frame_9.png", "frame_009a.png", "frame_10.png", "frame_100.png"]
    assert sorted(["bakul3_002_000100.png", "bakul3_002_00090.png"], key=natural_key)[0] == "bakul3_002_00090.png"


def test_same_order_as_the_two_keys_it_replaces():
    """flights.flight and pipelines.predict each had ``isdigit`` on the split parts: the same keys
    wherever that did not raise."""
    def before(name):
        return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]

    rng = random.Random(0)
    alphabet = "aB_-. 0123456789٣"
    for _ in range(5000):
        name = "".join(rng.choice(alphabet) for _ in range(rng.randint(0, 10)))
        assert natural_key(name) == before(name), name


def test_a_superscript_part_is_text():
    assert natural_key("a_1²") == ["a_", 1, "²"]  # isdigit("²") is True, int("²") fails
