"""docs/ROS.md names what the code has: plugin fixtures, player parameters, launch arguments."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ROS_MD = (REPO / "docs" / "ROS.md").read_text()


def _section(title: str) -> str:
    return ROS_MD.split(f"## {title}", 1)[1].split("\n## ", 1)[0]


def _table_names(text: str, header: str) -> set[str]:
    rows = text.split(header, 1)[1].split("\n\n", 1)[0].splitlines()[2:]
    return {re.match(r"\| `([^`]+)`", row).group(1) for row in rows}


def test_fixture_table_is_the_plugins() -> None:
    import diesel_ros.testing as plugin

    documented = _table_names(_section("Testing your controller with pytest"),
                              "| fixture | gives |")
    fixtures = {name for name in plugin.__all__ if name.startswith("diesel_")}
    assert documented == fixtures


def test_player_table_is_the_players_parameters() -> None:
    source = (REPO / "diesel_ros" / "nodes" / "player.py").read_text()
    declared = set(re.findall(r"declare_\w+\(\s*self, \"(\w+)\"", source))
    declared |= set(re.findall(r"_declare_names\(self, \"(\w+)\"", source))
    documented = _table_names(_section("Replaying a bag into a controller"),
                              "| parameter | default | meaning |")
    assert documented == declared


def test_every_launch_argument_is_mentioned() -> None:
    from diesel_ros.system import launching

    text = _section("Launch files")
    for table in ("CLOSED_LOOP_ARGUMENTS", "RECORD_ARGUMENTS", "REPLAY_ARGUMENTS"):
        for name in getattr(launching, table):
            assert f"`{name}`" in text, (table, name)


def test_no_link_leaves_the_repository() -> None:
    for target in re.findall(r"\]\(([^)]+)\)", ROS_MD):
        if target.startswith("#"):
            continue
        assert not target.startswith(("..", "/", "http")), target
        assert (REPO / "docs" / target.split("#")[0]).exists(), target
