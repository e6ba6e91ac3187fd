"""Sweep files are read safely, and every key and item keeps its line for error messages."""

import pytest

from ablate.errors import UserError
from ablate.plan.source import field_name, load

TEXT = """\
name: t
ablations:
  - double_q: false
  - {layer_norm: false, label: no-ln}
grid:
  policy_lr:
    - 1e-4
    - 3.0e-4
"""


def test_every_key_and_item_keeps_its_line():
    data, source = load(TEXT, "s.yaml")
    assert data["ablations"][1] == {"layer_norm": False, "label": "no-ln"}
    assert source.line(("name",)) == 1
    assert source.line(("ablations", 0)) == 3
    assert source.line(("ablations", 0, "double_q")) == 3
    assert source.line(("ablations", 1, "label")) == 4
    assert source.line(("grid", "policy_lr", 1)) == 8
    assert source.line(("grid", "policy_lr", 7)) == 6  # not in the file: its nearest ancestor's line
    assert source.where(("ablations", 1)) == "s.yaml:4: ablations[1]"


def test_exponents_without_a_dot_are_numbers_as_in_yaml_1_2():
    data, _ = load("a: 1e-4\nb: 3E5\nc: -2.5e-3\nd: 1_000\ne: '1e-4'\nf: 1e\n", "s.yaml")
    assert data == {"a": 1e-4, "b": 3e5, "c": -2.5e-3, "d": 1000, "e": "1e-4", "f": "1e"}


def test_field_names_read_like_the_file():
    assert field_name(("ablations", 3, "lr")) == "ablations[3].lr"
    assert field_name(("train", "steps")) == "train.steps"
    assert field_name(()) == ""


@pytest.mark.parametrize(("text", "message"), [
    ("name: x\ndatasets: [a\nseeds: 2\n", "s.yaml:3: YAML syntax: expected ',' or ']', but got ':'"),
    ("name: x\n  bad: indent\n", "s.yaml:2: YAML syntax: mapping values are not allowed here"),
    ("name: x\nname: y\n", "s.yaml:2: name: given twice (first on line 1)"),
    ("ablations:\n  - {lr: 1, lr: 2}\n", "s.yaml:2: ablations[0].lr: given twice (first on line 2)"),
    ("name: !!python/object/apply:os.system [echo hi]\n",
     "s.yaml:1: YAML syntax: could not determine a constructor for the tag "
     "'tag:yaml.org,2002:python/object/apply:os.system'"),
    ("1: x\n", "s.yaml:1: key '1' is not a name"),
    ("a: &x [*x]\n", "s.yaml:1: a[0]: a YAML alias refers to itself"),
])
def test_bad_yaml_is_one_line_with_file_and_line(text, message):
    with pytest.raises(UserError) as caught:
        load(text, "s.yaml")
    assert str(caught.value) == message


def test_merge_keys_and_anchors_work():
    data, _ = load("base: &b {layer_norm: false}\nablations:\n  - {<<: *b, double_q: false}\n", "s.yaml")
    assert data["ablations"] == [{"layer_norm": False, "double_q": False}]
