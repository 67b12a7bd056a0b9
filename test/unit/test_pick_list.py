"""manipulation.pick_list: the pick lists and dropboxes of /object_list and /dropbox, checked entry by entry."""
import pytest

from pick_helpers import CONFIG, DROPBOXES, PICK_LIST_2, load_config
from pr2_perception.manipulation.pick_list import (PickItem, PickListError, absent_items, parse_dropboxes,
                                                   parse_pick_list, read_dropboxes, read_pick_list)
from pr2_perception.manipulation.pick_place import ARM_FOR_GROUP
from pr2_perception.validation import InputError


def test_parses_the_project_config_files():
    boxes = parse_dropboxes(load_config("dropbox.yaml")["dropbox"])
    assert boxes == DROPBOXES
    assert all(type(v) is float for box in boxes for v in box.position)
    assert parse_pick_list(load_config("pick_list_2.yaml")["object_list"], boxes) == PICK_LIST_2
    # the whole loaded file ({object_list: [...]}) is accepted too
    assert [i.name for i in parse_pick_list(load_config("pick_list_1.yaml"))] == ["biscuits", "soap", "soap2"]
    assert len(parse_pick_list(load_config("pick_list_3.yaml"), boxes)) == 8
    # and the default arm mapping agrees with the dropbox names of the project (the box named left serves red)
    assert {box.group: box.name for box in boxes} == ARM_FOR_GROUP


@pytest.mark.parametrize("param, expected", [
    (None, "/object_list: expected a non-empty list"),
    ([], "/object_list: expected a non-empty list"),
    ([{"name": "soap", "group": "green"}, "book"], r"/object_list\[1\]: expected a mapping"),
    ([{"name": "soap"}], r"/object_list\[0\]\.group is required"),
    ([{"group": "red"}], r"/object_list\[0\]\.name is required"),
    ([{"name": "", "group": "red"}], r"/object_list\[0\]\.name = '': must not be empty"),
    ([{"name": "soap", "group": 3}], r"/object_list\[0\]\.group = 3: expected a string"),
    ([{"name": "soap", "group": "green", "colour": "red"}], r"unknown key /object_list\[0\]\.colour"),
    ([{"name": "soap", "group": "green"}, {"name": "soap", "group": "red"}],
     r"/object_list\[1\]\.name = 'soap': already used by /object_list\[0\]"),
    ([{"name": "soap", "group": "green"}, {"name": "book", "group": "blue"}],
     r"/object_list\[1\]\.group = 'blue': has no dropbox"),
])
def test_bad_pick_lists_name_the_entry(param, expected):
    with pytest.raises(PickListError, match=expected):
        parse_pick_list(param, DROPBOXES)


def test_pick_list_without_dropboxes_does_not_check_groups():
    assert parse_pick_list([{"name": "soap", "group": "blue"}]) == [PickItem("soap", "blue")]


@pytest.mark.parametrize("param, expected", [
    ({"boxes": []}, "/dropbox: expected a non-empty list"),
    ([{"name": "left", "group": "red"}], r"/dropbox\[0\]\.position is required"),
    ([{"name": "left", "group": "red", "position": [0, 1]}],
     r"/dropbox\[0\]\.position = \[0, 1\]: expected a list of 3"),
    ([{"name": "left", "group": "red", "position": [0, "a", 1]}],
     r"/dropbox\[0\]\.position\[1\] = 'a': expected a finite"),
    ([{"name": "left", "group": "red", "position": [0, True, 1]}], r"/dropbox\[0\]\.position\[1\] = True"),
    ([{"name": "left", "group": "red", "position": [0, float("nan"), 1]}], r"/dropbox\[0\]\.position\[1\] = nan"),
    ([{"name": "left", "group": "red", "position": "0 0 0"}], r"/dropbox\[0\]\.position = '0 0 0': expected a list"),
    ([{"name": "left", "group": "red", "position": [0, 0.71, 0.6]},
      {"name": "right", "group": "red", "position": [0, -0.71, 0.6]}],
     r"/dropbox\[1\]\.group = 'red': already used by /dropbox\[0\]"),
    ([{"name": "left", "group": "red", "position": [0, 0.71, 0.6]},
      {"name": "left", "group": "green", "position": [0, -0.71, 0.6]}],
     r"/dropbox\[1\]\.name = 'left': already used"),
])
def test_bad_dropboxes_name_the_entry(param, expected):
    with pytest.raises(PickListError, match=expected):
        parse_dropboxes(param)


def test_pick_list_error_is_an_input_error():
    assert issubclass(PickListError, InputError) and issubclass(PickListError, ValueError)


def test_files_are_read_with_their_name_in_errors(tmp_path):
    assert read_dropboxes(CONFIG / "dropbox.yaml") == DROPBOXES
    assert read_pick_list(CONFIG / "pick_list_2.yaml", DROPBOXES) == PICK_LIST_2
    bad = tmp_path / "pick.yaml"
    bad.write_text("object_list:\n  - {name: soap}\n")
    with pytest.raises(PickListError, match=rf"{bad}: object_list\[0\]\.group is required"):
        read_pick_list(bad)
    with pytest.raises(PickListError, match=rf"cannot read pick list {tmp_path / 'none.yaml'}"):
        read_pick_list(tmp_path / "none.yaml")


def test_absent_items_are_the_names_the_world_does_not_hold():
    items = parse_pick_list([{"name": "soap", "group": "green"}, {"name": "book", "group": "red"},
                             {"name": "mug", "group": "red"}])
    assert absent_items(items, ["soap", "book_1", "book"]) == ["mug"]
    assert absent_items(items, []) == ["soap", "book", "mug"]
