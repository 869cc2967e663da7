from pathlib import Path

import pytest

from psychotact.config import Settings, load_settings, save_settings
from psychotact.errors import InputError


def test_defaults_env_and_file_precedence(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = tmp_path / "s.toml"
    cfg.write_text('stimulator = "/dev/rfcomm0"\nglobal_cap_ma = 5.0\n')
    monkeypatch.setenv("PSYCHOTACT_GLOBAL_CAP_MA", "4.0")
    s = load_settings(cfg, stimulator="socket://127.0.0.1:7777")
    assert s.global_cap_ma == 4.0  # environment beats the file
    assert s.stimulator == "socket://127.0.0.1:7777"  # the command line beats both
    assert s.watchdog_s == Settings().watchdog_s


def test_detector_parameters_come_from_the_detector_table(tmp_path: Path) -> None:
    cfg = tmp_path / "s.toml"
    cfg.write_text("[detector]\nbaseline_samples = 4000\nalpha_th = 6.5\n")
    s = load_settings(cfg)
    assert s.detector.baseline_samples == 4000 and s.detector.alpha_th == 6.5
    assert s.detector.alpha == 0.09  # the thesis's value where the file says nothing
    save_settings(s, cfg)
    assert load_settings(cfg) == s


def test_bad_detector_value_names_the_field(tmp_path: Path) -> None:
    cfg = tmp_path / "s.toml"
    cfg.write_text("[detector]\nbeta = 0.5\n")
    with pytest.raises(InputError, match=r"detector\.beta"):
        load_settings(cfg)


def test_keys_must_be_one_character(tmp_path: Path) -> None:
    cfg = tmp_path / "s.toml"
    cfg.write_text('[keys]\nmapping = "ctrl+m"\n')
    with pytest.raises(InputError, match="keys"):
        load_settings(cfg)


def test_overrides_are_recorded_and_never_saved(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from psychotact.config import save_edits

    cfg = tmp_path / "s.toml"
    cfg.write_text("global_cap_ma = 5.0\n")
    monkeypatch.setenv("PSYCHOTACT_ESKIN", "socket://127.0.0.1:9")
    s = load_settings(cfg, data_dir=tmp_path / "d")
    assert s.settings_file == cfg
    assert s.overrides == {
        "data_dir": "--data-dir",
        "eskin": "$PSYCHOTACT_ESKIN",
    }
    live = save_edits(s, {"watchdog_s": "2", "eskin": "sim://"})  # eskin is overridden: ignored
    assert cfg.read_text().count("=") == 2 and "watchdog_s = 2.0" in cfg.read_text()
    assert live.eskin == "socket://127.0.0.1:9" and live.data_dir == tmp_path / "d"
    assert live.watchdog_s == 2.0 and live.overrides == s.overrides


def test_watchdog_below_two_heartbeats_is_refused() -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="twice"):
        Settings(watchdog_s=0.1)
    assert Settings(watchdog_s=0.4).watchdog_s == 0.4
