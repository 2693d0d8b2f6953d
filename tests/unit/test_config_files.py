"""The one configuration finder (delta_ros.config_files) and the bag's message-definition
prefixes, both on the ament index: the order searched, the override, the one-line refusal."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_share_directory
from ament_index_python.search_paths import get_search_paths

from delta_bag import msgdefs
from delta_bringup import scenario
from delta_ros import config_files
from delta_ros.config_files import (
    ConfigNotFoundError,
    config_candidates,
    find_config_dir,
    find_config_file,
)

REPO = Path(__file__).resolve().parents[2]
SHARE = Path(get_package_share_directory("delta_sim")) / "config"
OUTSIDE = "/nowhere/site-packages/delta_sim/params.py"  # a module not in a checkout


def test_the_checkout_comes_first_then_the_installed_share() -> None:
    assert config_candidates("delta_sim", "robot.yaml") == [
        REPO / "config" / "robot.yaml",
        SHARE / "robot.yaml",
    ]
    assert find_config_file("delta_sim", "robot.yaml") == REPO / "config" / "robot.yaml"


def test_outside_a_checkout_the_share_is_found_through_the_ament_index() -> None:
    assert config_candidates("delta_sim", "robot.yaml", module_file=OUTSIDE) == [
        SHARE / "robot.yaml"
    ]
    assert find_config_file("delta_sim", "robot.yaml", module_file=OUTSIDE) == SHARE / "robot.yaml"


def test_the_override_is_the_only_place_searched(monkeypatch, tmp_path: Path) -> None:
    given = tmp_path / "mine.yaml"  # need not exist: the reader's error names it
    monkeypatch.setenv("DELTA_ROBOT_YAML", str(given))
    assert config_candidates("delta_sim", "robot.yaml", "DELTA_ROBOT_YAML") == [given]
    assert find_config_file("delta_sim", "robot.yaml", "DELTA_ROBOT_YAML") == given
    monkeypatch.setenv("DELTA_CONFIG_DIR", str(tmp_path))
    assert find_config_dir("delta_bringup", "robot.yaml", "DELTA_CONFIG_DIR") == tmp_path
    assert scenario.config_dir() == tmp_path


def test_a_missing_file_is_reported_where_it_was_expected_first() -> None:
    assert find_config_file("delta_sim", "absent.yaml") == REPO / "config" / "absent.yaml"
    assert find_config_file("not_a_package", "x.yaml", module_file=OUTSIDE) == Path("config/x.yaml")


def test_the_bring_ups_directory_is_the_checkouts_then_the_share() -> None:
    assert find_config_dir("delta_bringup", "robot.yaml") == REPO / "config"
    assert scenario.config_dir() == REPO / "config"
    share = Path(get_package_share_directory("delta_bringup")) / "config"
    assert find_config_dir("delta_bringup", "robot.yaml", module_file=OUTSIDE) == share


def test_no_directory_is_refused_on_one_line_naming_each_place(monkeypatch) -> None:
    with pytest.raises(ConfigNotFoundError) as caught:
        find_config_dir("delta_bringup", "absent.yaml", "DELTA_CONFIG_DIR")
    message = str(caught.value)
    assert "\n" not in message
    share = Path(get_package_share_directory("delta_bringup")) / "config"
    assert str(REPO / "config") in message and str(share) in message
    assert "DELTA_CONFIG_DIR" in message
    # nothing to search at all (not installed, not in a checkout): said so
    monkeypatch.setattr(config_files, "package_share", lambda package: None)
    with pytest.raises(ConfigNotFoundError, match="no checkout, no installed share"):
        find_config_dir("delta_bringup", "robot.yaml", module_file=OUTSIDE)


def test_package_share_is_none_without_the_ament_prefix(monkeypatch) -> None:
    assert config_files.package_share("delta_sim") == SHARE.parent
    assert config_files.package_share("not_a_package") is None
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    assert config_files.package_share("delta_sim") is None


def test_message_definitions_are_searched_on_the_ament_prefixes_then_sys_prefix(
    monkeypatch,
) -> None:
    expected = [Path(p) for p in get_search_paths()]
    expected += [Path(sys.prefix)] if Path(sys.prefix) not in expected else []
    assert msgdefs.search_prefixes() == expected
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    assert msgdefs.search_prefixes() == [Path(sys.prefix)]
