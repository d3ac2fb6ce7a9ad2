import json
import subprocess
import sys
from pathlib import Path

import pytest

from learning.episodes import read_episodes
from wheelchair_ppr.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_rollout_obstacle(tmp_path, capsys):
    out = tmp_path / "o.json"
    assert main(["rollout", "--sim", "grid", "--task", "obstacle", "--steps", "100", "--seed", "4",
                 "--out", str(out)]) == 0
    data = read_episodes(out)
    assert data.n_steps == 100 and len(data.episodes) == 34
    assert data.meta["task"] == "obstacle" and data.meta["seed"] == 4
    assert len(data.meta["states"]) == 34
    again = tmp_path / "again.json"
    main(["rollout", "--task", "obstacle", "--steps", "100", "--seed", "4", "--out", str(again)])
    assert json.loads(out.read_text()) == json.loads(again.read_text())


def test_rollout_pathfinding_and_abnormal(tmp_path):
    out = tmp_path / "p.json"
    assert main(["rollout", "--task", "pathfinding", "--repetitions", "3", "--out", str(out)]) == 0
    data = read_episodes(out)
    assert len(data.episodes) == 15 and len(data.observations) == 256 + 16
    out = tmp_path / "a.json"
    assert main(["rollout", "--task", "obstacle-abnormal", "--steps", "30", "--out", str(out)]) == 0
    assert read_episodes(out).meta["task"] == "obstacle-abnormal"


def test_a_segment_whose_teacher_never_arrives_is_told(tmp_path, capsys):
    """On a map of the user's where F is not the north-east corner of its room, the E -> F
    teacher (north, then east) never ends its segment: rollout says so in one line instead of
    leaving 200-step episodes unexplained. On the default map it says nothing."""
    from wheelchair_ppr.commands.rollout import unreached_segments

    lines = ["####################",
             "#A.......#.......B.#",
             "#........#.........#",
             "#..................#",
             "#####.######.#######",
             "#.C......#.....D...#",
             "#..................#",
             "####.#########.#####",
             "#..E.....#.....F...#",
             "#..................#",
             "####################"]
    path = tmp_path / "six.txt"
    path.write_text("\n".join(lines) + "\n")
    assert main(["rollout", "--task", "pathfinding", "--repetitions", "2", "--map", str(path),
                 "--out", str(tmp_path / "p.json")]) == 0
    out = capsys.readouterr().out
    assert "note: the E-F teacher did not reach the segment's last cell in 2 of 2 traversals" in out
    assert "A-B teacher" not in out
    assert main(["rollout", "--task", "pathfinding", "--repetitions", "2", "--out", str(tmp_path / "d.json")]) == 0
    assert "note:" not in capsys.readouterr().out
    assert unreached_segments(["A-B", "E-F", "A-B", "E-F"], [True, False, True, True]) == [
        "note: the E-F teacher did not reach the segment's last cell in 1 of 2 traversals (each held to its "
        "cap of steps; docs/grid-world.md)"]
    assert unreached_segments(None, None) == []


def test_map_picture(tmp_path):
    episodes = tmp_path / "o.json"
    main(["rollout", "--task", "obstacle", "--steps", "60", "--out", str(episodes)])
    png = tmp_path / "map.png"
    assert main(["map", "--out", str(png), "--episodes", str(episodes)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    custom = tmp_path / "room.txt"
    custom.write_text("######\n#A..B#\n#C.D.#\n#E..F#\n######\n")
    assert main(["map", "--map", str(custom), "--out", str(tmp_path / "room.png")]) == 0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["rollout", "--task", "pathfinding", "--steps", "10", "--out", "{tmp}/x.json"], "takes --repetitions"),
        (["rollout", "--task", "obstacle", "--steps", "-3", "--out", "{tmp}/x.json"], "the limit of --steps"),
        (["rollout", "--task", "obstacle", "--steps", "10", "--out", "{tmp}/no/x.json"], "does not exist"),
        (["rollout", "--task", "obstacle", "--steps", "10", "--map", "{tmp}/none.txt", "--out", "{tmp}/x.json"],
         "no such map file"),
        (["rollout", "--task", "pathfinding", "--repetitions", "1", "--map", "{tmp}/small.txt", "--out",
          "{tmp}/x.json"], "needs waypoints A..F"),
        (["map", "--out", "{tmp}/m.png", "--episodes", "{tmp}/bad.json"], "not JSON"),
        (["map", "--out", "{tmp}/m.png", "--map", "{tmp}/broken.txt"], "broken.txt:2:3: unknown character"),
    ],
)
def test_user_mistakes_exit_2_with_one_line(tmp_path, capsys, argv, message):
    (tmp_path / "small.txt").write_text("####\n#..#\n####\n")
    (tmp_path / "broken.txt").write_text("####\n#.?#\n####\n")
    (tmp_path / "bad.json").write_text("{oops")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.json").exists()


def test_console_command_is_installed(tmp_path):
    exe = Path(sys.executable).with_name("wheelchair-ppr")
    out = tmp_path / "o.json"
    done = subprocess.run([str(exe), "rollout", "--task", "obstacle", "--steps", "9", "--out", str(out)],
                          capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    bad = subprocess.run([str(exe), "rollout", "--task", "obstacle", "--steps", "9", "--out", str(tmp_path),],
                         capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and "is a folder" in bad.stderr


def test_learn_one_segment(tmp_path, capsys):
    episodes = tmp_path / "p.json"
    main(["rollout", "--task", "pathfinding", "--repetitions", "4", "--seed", "1", "--out", str(episodes)])
    model = tmp_path / "ef.json"
    assert main(["learn", str(episodes), "--segment", "E-F", "--out", str(model)]) == 0
    assert "from 4 episodes" in capsys.readouterr().out
    assert main(["evaluate", str(model), "--task", "pathfinding", "--segment", "E-F", "--trials", "2"]) == 0
    assert "pathfinding E-F: RMSD" in capsys.readouterr().out
    assert main(["learn", str(episodes), "--segment", "Z-Q", "--out", str(tmp_path / "x.json")]) == 2
    assert "no episode of segment 'Z-Q'" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


@pytest.mark.parametrize("argv", [
    ["rollout", "--task", "pathfinding", "--repetitions", "1", "--out", "{tmp}/x.json"],
    ["rollout", "--sim", "bullet", "--task", "pathfinding", "--repetitions", "1", "--out", "{tmp}/x.json"],
    ["evaluate", "{tmp}/model.json", "--task", "pathfinding"],
])
def test_missing_waypoints_are_found_before_any_world_is_built(tmp_path, capsys, monkeypatch, argv):
    from sim.world import GridWorld

    room = tmp_path / "room.txt"
    room.write_text("#" * 60 + "\n" + ("#" + "." * 58 + "#\n") * 40 + "#" * 60 + "\n")
    model = tmp_path / "model.json"
    assert main(["rollout", "--task", "obstacle", "--steps", "30", "--out", str(tmp_path / "e.json")]) == 0
    assert main(["learn", str(tmp_path / "e.json"), "--out", str(model)]) == 0

    def refuse(self):
        raise AssertionError("the world was built before the waypoints were checked")

    monkeypatch.setattr(GridWorld, "_build", refuse)
    capsys.readouterr()
    code = main([a.replace("{tmp}", str(tmp_path)) for a in argv] + ["--map", str(room)])
    err = capsys.readouterr().err
    assert code == 2 and "needs waypoints A..F" in err and len(err.strip().splitlines()) == 1


def test_one_command_loads_only_its_own_module():
    """The parser of one command imports that command's module alone (a user's command starts
    without the learners' imports); it parses the command as the full parser does."""
    from wheelchair_ppr import cli

    code = ("import sys; from wheelchair_ppr import cli; cli.build_parser('render'); "
            "print(sorted(m for m in sys.modules if m.startswith(('wheelchair_ppr.commands.', 'learning.ppr_learn'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "['wheelchair_ppr.commands.common', 'wheelchair_ppr.commands.render']"
    argv = ["render", "--out", "x.png", "--state", "6", "14", "3", "--width", "64"]
    one, full = vars(cli.build_parser("render").parse_args(argv)), vars(cli.build_parser().parse_args(argv))
    assert one.keys() == full.keys() and all(one[k] == full[k] for k in one if k != "_parser")
