from pathlib import Path

import pytest

from psychotact.files.datadir import (
    CLONE,
    USER_DATA,
    clone_root,
    default_data_dir,
    user_data_dir,
)


def test_run_from_this_clone_the_data_folder_is_its_subjects(repo_root: Path) -> None:
    assert clone_root() == repo_root
    assert default_data_dir() == (repo_root / "subjects", CLONE)


def test_a_package_in_site_packages_is_not_a_clone(tmp_path: Path) -> None:
    site = tmp_path / "lib" / "python3.11" / "site-packages"
    (site / "psychotact").mkdir(parents=True)
    assert clone_root(site / "psychotact") is None
    (site / "pyproject.toml").write_text('[project]\nname = "something-else"\n')
    assert clone_root(site / "psychotact") is None
    (site / "pyproject.toml").write_text("[project\n")
    assert clone_root(site / "psychotact") is None
    (site / "pyproject.toml").write_text('[project]\nname = "psychotact"\n')
    assert clone_root(site / "psychotact") == site


def test_installed_elsewhere_the_data_folder_is_the_user_data_folder(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setattr("psychotact.files.datadir.clone_root", lambda: None)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr("sys.platform", "linux")
    assert default_data_dir() == (tmp_path / "xdg" / "psychotact", USER_DATA)


def test_user_data_folder_per_platform(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("HOME", str(tmp_path))
    assert user_data_dir("linux", {}) == tmp_path / ".local" / "share" / "psychotact"
    assert user_data_dir("linux", {"XDG_DATA_HOME": "/d"}) == Path("/d/psychotact")
    # a relative XDG_DATA_HOME is invalid (XDG spec) and ignored
    assert user_data_dir("linux", {"XDG_DATA_HOME": "rel"}) == tmp_path / ".local/share/psychotact"
    assert user_data_dir("darwin", {}) == tmp_path / "Library/Application Support/psychotact"
    assert user_data_dir("win32", {"LOCALAPPDATA": "/L"}) == Path("/L/psychotact")
    assert user_data_dir("win32", {}) == tmp_path / "AppData" / "Local" / "psychotact"
