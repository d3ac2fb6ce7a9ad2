import json

import pytest

from sim.maps import MapError, load_map, load_route, parse_map, route_path_for, shortest_chain


def test_default_map_counts():
    grid = load_map()
    assert (grid.width, grid.height) == (20, 20)
    assert grid.n_free == 275
    assert sorted(grid.waypoints) == list("ABCDEF")
    assert grid.walls[0].all() and grid.walls[-1].all() and grid.walls[:, 0].all() and grid.walls[:, -1].all()


def test_coordinates_first_line_is_north():
    grid = parse_map("#####\n#A..#\n#..B#\n#####\n")
    assert grid.waypoints["A"] == (1, 2)  # line 2 of 4 -> y = 2
    assert grid.waypoints["B"] == (3, 1)
    assert not grid.is_wall(1, 2) and grid.is_wall(0, 2)


@pytest.mark.parametrize(
    "text, where, what",
    [
        ("####\n#..#\n#...#\n####\n", "<m>:3:5", "not rectangular"),
        ("####\n#...\n####\n", "<m>:2:4", "not enclosed"),
        ("####\n#.x#\n####\n", "<m>:2:3", "unknown character 'x'"),
        ("#####\n#A.A#\n#####\n", "<m>:2:4", "waypoint A appears twice"),
        ("", "<m>", "empty"),
        ("####\n####\n####\n", "<m>", "no free cell"),
    ],
)
def test_malformed_maps_name_line_and_column(text, where, what):
    with pytest.raises(MapError) as err:
        parse_map(text, "<m>")
    assert str(err.value).startswith(where) and what in str(err.value)


def test_missing_waypoint():
    with pytest.raises(MapError, match="missing waypoints C, D"):
        parse_map("#####\n#AB.#\n#####\n", "<m>", required_waypoints="ABCD")


def test_missing_map_file(tmp_path):
    with pytest.raises(MapError, match="no such map file"):
        load_map(tmp_path / "nope.txt")


def test_default_route_is_valid_and_not_shortest():
    grid = load_map()
    route = load_route(grid, grid.path)
    assert route.names() == ["A-B", "B-C", "C-D", "D-E", "E-F"]
    longer = 0
    for a, b, cells in route.segments:
        assert cells[0] == grid.waypoints[a] and cells[-1] == grid.waypoints[b]
        assert len(set(cells)) == len(cells)
        longer += len(cells) > len(shortest_chain(grid, cells[0], cells[-1]))
    assert longer >= 2  # the user's preferred route is not the shortest one


def test_route_file_errors(tmp_path):
    text = "#######\n#A.B.C#\n#D.E.F#\n#######\n"
    path = tmp_path / "m.txt"
    path.write_text(text)
    grid = load_map(path)
    route = load_route(grid, path)  # no route file: shortest chains between consecutive waypoints
    assert [len(c) for _, _, c in route.segments][0] == 3
    bad = {"format": "ppr-route", "version": 1, "start_heading": 0,
           "segments": [{"cells": [[1, 2], [3, 2]]}] + [{"cells": c} for c in ([[3, 2], [5, 2]],) * 4]}
    route_path_for(path).write_text(json.dumps(bad))
    with pytest.raises(MapError, match="segment A-B, cell 1 \\[3, 2\\] is not one forward move"):
        load_route(grid, path)
    route_path_for(path).write_text("{")
    with pytest.raises(MapError, match="route.json:1:2: not JSON"):
        load_route(grid, path)
