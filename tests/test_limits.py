"""The stated limits: one table, checked at parse time, listed in the README."""

from pathlib import Path

import pytest

from sim.bullet.noise import PRESETS
from wheelchair_ppr.cli import main
from wheelchair_ppr.commands.common import LIMITS, NOISE_PRESETS, reader_limits

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def test_the_readme_lists_every_limit():
    section = README[README.index("## Limits"):]
    section = section[: section.index("\n## ") if "\n## " in section else None]
    for name, (_low, high) in LIMITS.items():
        assert f"--{name}" in section, name
        shown = {f"{high:,}", f"{high:g}", str(high), f"{high:.0e}".replace("e+0", "e")} if name != "seed" else {"2**63 - 1"}
        assert any(s in section for s in shown), (name, high)
    limits = reader_limits()
    assert f"{limits['file bytes'] // 2**20} MiB" in section
    assert f"{limits['nesting depth']} deep" in section
    assert f"{limits['map side']} x {limits['map side']}" in section
    assert f"{limits['map bytes']:,} bytes" in section


def test_noise_presets_match_the_bullet_worlds():
    assert NOISE_PRESETS == tuple(PRESETS)


def cli(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


@pytest.mark.parametrize("name", sorted(LIMITS))
def test_each_limit_is_checked_with_the_limit_in_the_message(name, capsys):
    from wheelchair_ppr.cli import build_parser

    low, high = LIMITS[name]
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    found = 0
    for command, sub in commands.items():
        for action in sub._actions:
            if f"--{name}" not in action.option_strings:
                continue
            found += 1
            too_big = str(high * 10 + 1 if isinstance(high, int) else high * 10)
            for bad in (too_big, str(low - 1), "nan", "x"):
                code, err = cli([command, f"--{name}", bad], capsys)
                assert code == 2 and len(err.strip().splitlines()) == 1, (command, bad, err)
                assert f"argument --{name}" in err, err
            code, err = cli([command, f"--{name}", too_big], capsys)
            shown = f"{high:,}" if isinstance(high, int) else f"{high:g}"
            assert shown in err, err
    assert found, f"no command takes --{name}"
