"""Pick lists (rosparam /object_list) and dropboxes (rosparam /dropbox), parsed and checked
(pr2_perception.validation): every entry a mapping of the right keys and types, no name twice, every pick-list
group with a dropbox. The one parser for pick lists, used by the node, the demo, training (the model names) and
the evaluation."""
from dataclasses import dataclass
from typing import List, Tuple

from ..validation import Checked, InputError, spec
from ..yaml_file import read_yaml

Position = Tuple[float, float, float]


class PickListError(InputError):
    """A pick list or dropbox list that cannot be used; the message names the bad entry."""


@dataclass(frozen=True)
class PickItem(Checked):
    error = PickListError
    name: str = spec(nonempty=True)
    group: str = spec(nonempty=True)


@dataclass(frozen=True)
class Dropbox(Checked):
    error = PickListError
    name: str = spec(nonempty=True)
    group: str = spec(nonempty=True)
    position: Position = spec()


def _entries(param, key, where, kind):
    """The entries of the rosparam value (a list) or of the loaded file ({key: [...]}), each parsed as `kind`."""
    if isinstance(param, dict) and set(param) == {key}:
        param = param[key]
    if not isinstance(param, (list, tuple)) or not param:
        raise PickListError(f"{where}: expected a non-empty list of entries, got {param!r}")
    return [kind.from_dict(entry, f"{where}[{i}]") for i, entry in enumerate(param)]


def _unique(entries, where, *keys):
    for k in keys:
        seen = {}
        for i, entry in enumerate(entries):
            value = getattr(entry, k)
            if value in seen:
                raise PickListError(f"{where}[{i}].{k} = {value!r}: already used by {where}[{seen[value]}]")
            seen[value] = i


def parse_dropboxes(dropbox_param, where="/dropbox") -> List[Dropbox]:
    """rosparam /dropbox ([{name, group, position: [x, y, z]}, ...]) -> Dropboxes; one box per group and name."""
    boxes = _entries(dropbox_param, "dropbox", where, Dropbox)
    _unique(boxes, where, "group", "name")
    return boxes


def parse_pick_list(object_list_param, dropboxes=None, where="/object_list") -> List[PickItem]:
    """rosparam /object_list ([{name, group}, ...]) -> PickItems in order; with dropboxes, every group needs one."""
    items = _entries(object_list_param, "object_list", where, PickItem)
    _unique(items, where, "name")
    if dropboxes is not None:
        groups = sorted({box.group for box in dropboxes})
        for i, item in enumerate(items):
            if item.group not in groups:
                raise PickListError(f"{where}[{i}].group = {item.group!r}: has no dropbox (dropbox groups: "
                                    f"{', '.join(groups)})")
    return items


def absent_items(pick_list: List[PickItem], world_objects) -> List[str]:
    """Names on the pick list that are none of the world's objects (world_objects: their names and models): in a
    simulated world this is known before perception runs, so it can be said once, plainly."""
    present = set(world_objects)
    return [item.name for item in pick_list if item.name not in present]


def read_pick_list(path, dropboxes=None) -> List[PickItem]:
    """A pick-list YAML file (object_list: [{name, group}, ...]); errors name the file and the entry."""
    data = read_yaml(path, PickListError, "pick list")
    try:
        return parse_pick_list(data, dropboxes, where="object_list")
    except PickListError as exc:
        raise PickListError(f"{path}: {exc}") from None


def read_dropboxes(path) -> List[Dropbox]:
    """A dropbox YAML file (dropbox: [{name, group, position}, ...]); errors name the file and the entry."""
    data = read_yaml(path, PickListError, "dropbox list")
    try:
        return parse_dropboxes(data, where="dropbox")
    except PickListError as exc:
        raise PickListError(f"{path}: {exc}") from None


__all__ = ["PickItem", "Dropbox", "PickListError", "Position", "parse_pick_list", "parse_dropboxes",
           "read_pick_list", "read_dropboxes"]
