"""evaluate_scenes' own worlds (--world WORLD:PICK_LIST[:DROPBOX]): each bad part named in one line."""
import pytest

from pr2_perception.cli.evaluate_scenes import _course_scene, _own_world
from pr2_perception.resources import config_path
from pr2_perception.validation import InputError


def _world(tmp_path, scene_num_line="test_scene_num: 7\n"):
    text = config_path("worlds", "test1.yaml").read_text().replace("test_scene_num: 1\n", scene_num_line)
    path = tmp_path / "mine.yaml"
    path.write_text(text)
    return path


def test_an_own_world_is_judged_under_its_own_scene_number(tmp_path):
    scene, world, pick_list, dropboxes = _own_world(f"{_world(tmp_path)}:{config_path('pick_list_1.yaml')}")
    assert scene == 7 and world.test_scene_num == 7
    assert [i.name for i in pick_list] == [i.name for i in _course_scene(1)[2]]
    assert {b.group for b in dropboxes} == {"red", "green"}


@pytest.mark.parametrize("entry, expected", [
    ("{world}", "expected WORLD:PICK_LIST"),
    ("{world}:", "expected WORLD:PICK_LIST"),
    ("{world}:/no/such/list.yaml", "/no/such/list.yaml"),
    ("no_such_world:{pick_list}", "no world 'no_such_world'"),
    ("{world}:{pick_list}:/no/such/boxes.yaml", "/no/such/boxes.yaml"),
])
def test_bad_entries_name_what_is_wrong(tmp_path, entry, expected):
    entry = entry.format(world=_world(tmp_path), pick_list=config_path("pick_list_1.yaml"))
    with pytest.raises(InputError, match=expected.replace("/", ".").replace("(", ".")):
        _own_world(entry)


def test_a_world_without_a_scene_number_is_refused(tmp_path):
    with pytest.raises(InputError, match="test_scene_num: missing"):
        _own_world(f"{_world(tmp_path, '')}:{config_path('pick_list_1.yaml')}")
