import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from psychotact.cli import main


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    try:
        code = main(list(argv))
    except SystemExit as e:  # argparse exits for usage errors and --help
        code = int(e.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def test_help_lists_every_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--help")
    assert code == 0
    for name in ("validate", "map", "subject", "bench", "sim", "app"):
        assert re.search(rf"^\s+{name}\s+\S", out, re.M), name


def test_validate_shipped_protocols_exits_0(
    capsys: pytest.CaptureFixture[str], repo_root: Path
) -> None:
    files = sorted(str(p) for p in (repo_root / "protocols").glob("*.toml"))
    code, out, err = run(capsys, "validate", *files)
    assert code == 0, err
    assert out.count(": ok (protocol)") == 5


def test_validate_without_files_checks_the_protocols_in_force(
    capsys: pytest.CaptureFixture[str], repo_root: Path, tmp_path: Path
) -> None:
    code, out, err = run(capsys, "validate")
    assert code == 0, err
    assert out.count(": ok (protocol, packaged)") == 5
    own = tmp_path / "protocols"  # next to the settings file (conftest)
    own.mkdir()
    shutil.copy(repo_root / "protocols" / "pd.toml", own / "fd.toml")
    code, out, err = run(capsys, "validate")
    assert code == 2
    assert out.count(": ok (protocol, packaged)") == 4
    assert err.strip() == f"{own / 'fd.toml'}: task: file declares PD, expected FD"


def test_validate_broken_copy_exits_2_naming_file_and_field(
    capsys: pytest.CaptureFixture[str], repo_root: Path, tmp_path: Path
) -> None:
    broken = tmp_path / "fd.toml"
    broken.write_text(
        (repo_root / "protocols" / "fd.toml").read_text().replace('id = "ring"', 'id = "rng"')
    )
    code, _, err = run(capsys, "validate", str(broken))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"{broken}: classes")


def test_validate_lists_every_problem_of_a_file_one_line_each(
    capsys: pytest.CaptureFixture[str], repo_root: Path, tmp_path: Path
) -> None:
    text = (repo_root / "protocols" / "fd.toml").read_text()
    text = text.replace('key = "2"', 'key = "1"', 1).replace(
        "repetitions = 5", 'repetitions = 5\ncolour = "red"', 1
    )
    head, validation = text.split('id = "validation"')
    validation = validation.replace("visual_feedback = false", "visual_feedback = true", 1)
    bad = tmp_path / "fd.toml"
    bad.write_text(head + 'id = "validation"' + validation)
    for argv in (["validate", str(bad)], ["--debug", "validate", str(bad)]):
        code, _, err = run(capsys, *argv)
        assert code == 2
        lines = [line for line in err.splitlines() if line.startswith(str(bad))]
        assert len(lines) == 3, err
        assert "more problem" not in err
        joined = "\n".join(lines)
        assert f"{bad}: classes: response key(s) ['1'] used by more than one class" in lines
        assert f"{bad}: colour: Extra inputs are not permitted" in lines
        assert "phases.2: visual_feedback" in joined


def test_validate_reports_each_bad_file_on_its_own_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    (tmp_path / "a.toml").write_text("task = [")
    (tmp_path / "b.toml").write_text("hello = 1")
    code, _, err = run(
        capsys,
        "validate",
        str(tmp_path / "a.toml"),
        str(tmp_path / "b.toml"),
        str(tmp_path / "c.toml"),
    )
    assert code == 2
    assert len(err.strip().splitlines()) == 3
    assert "no such file" in err


def test_validate_a_mapping(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_file = tmp_path / "m.toml"
    assert run(capsys, "map", "export", "--default", "--out", str(out_file))[0] == 0
    code, out, _ = run(capsys, "validate", str(out_file))
    assert code == 0 and "ok (mapping, 2 warnings)" in out
    assert out.count(": warning: pads.") == 2  # one line per problem
    out_file.write_text(out_file.read_text().replace("1 = [\n    33,\n]", "1 = [\n    47,\n]"))
    code, _, err = run(capsys, "validate", str(out_file))
    assert code == 2 and "sensors.1" in err and "anode" in err


def test_every_command_that_writes_takes_its_target_as_out(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """Issue 31, item 8: ``map export OUT`` was positional where analyze and export bids
    take --out."""
    target = tmp_path / "m.toml"
    code, out, err = run(capsys, "map", "export", "--default", "--out", str(target))
    assert code == 0 and out == f"wrote {target}\n" and target.exists(), err
    for argv in (["map", "export"], ["analyze"], ["export", "bids"]):
        code, out, _ = run(capsys, *argv, "--help")
        assert code == 0 and re.search(r"^\s+--out \w+", out, re.M), argv


def test_map_show_of_an_old_file_says_how_it_was_read(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    old = tmp_path / "old.toml"
    old.write_text("schema_version = 1\n[forearm]\nanodes = [47, 48]\n[sensors]\n1 = [33]\n")
    code, out, err = run(capsys, "map", "show", "--file", str(old))
    assert code == 0 and "| A1 ch 47 |" in out
    assert err.count("\n") == 1 and err.startswith(f"note: {old}: schema 1 lists pad(s) 47, 48")
    code, out, _ = run(capsys, "validate", str(old))
    assert code == 0 and f"{old}: warning: schema 1 lists pad(s) 47, 48 as anodes" in out


def test_map_show_default_can_be_read_off(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "map", "show", "--default")
    assert code == 0
    assert "62 cathode pads, 2 unconnected matrix position(s) (47, 48)" in out
    assert "2 anode electrode(s), not matrix pads: A1 on channel 47" in out
    # the anodes are drawn apart (between the dorsal matrices), their positions as ·
    dorsal = next(line for line in out.splitlines() if line.startswith("D1 dorsal"))
    assert dorsal.index("anodes") > dorsal.index("D1 dorsal") and "D2 dorsal" in dorsal
    assert "| A1 ch 47 |" in out and "| A2 ch 48 |" in out
    assert "|   13  |   14  |   ·   |   ·   |" in out
    assert "ANODE" not in out
    assert "pad 62 <- sensors 60, 63" in out
    assert "64 of 64 sensors mapped" in out
    for title in ("V1 volar", "V2 volar", "D1 dorsal", "D2 dorsal"):
        assert title in out


def test_subject_new_and_list(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    data = tmp_path / "d"
    assert run(capsys, "--data-dir", str(data), "subject", "new", "07", "--age", "30")[0] == 0
    assert (data / "sub-07" / "mapping.toml").exists()
    code, out, _ = run(capsys, "--data-dir", str(data), "subject", "list")
    head, line = out.splitlines()
    assert code == 0 and head.split()[:3] == ["subject", "folder", "mapping"]
    assert line.startswith("sub-07  ") and str(data / "sub-07") in line
    assert "ok, 2 warning(s)" in line and line.endswith("none")  # no calibration, no sessions
    code, out, _ = run(capsys, "--data-dir", str(data), "map", "show", "--subject", "sub-07")
    assert code == 0 and out.startswith("Mapping of sub-07, ")  # sub-07 is 07
    code, _, err = run(capsys, "--data-dir", str(data), "subject", "new", "07")
    assert code == 2 and "already exists" in err
    code, _, err = run(capsys, "--data-dir", str(data), "subject", "new", "bad-id")
    assert code == 2 and "\n" not in err.strip()
    assert "letters and digits only" in err and "pattern" not in err  # the rule in words
    code, out, _ = run(capsys, "--data-dir", str(data), "map", "show", "--subject", "07")
    assert code == 0 and "62 cathode pads" in out


def test_data_dir_from_environment(capsys: pytest.CaptureFixture[str], data_dir: Path) -> None:
    assert run(capsys, "subject", "new", "A1")[0] == 0
    assert (data_dir / "sub-A1" / "subject.toml").exists()


def test_unknown_subject_is_one_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "map", "show", "--subject", "nobody")
    assert code == 2
    assert err.count("\n") == 1 and "no subject 'nobody'" in err


def test_wrong_flag_exits_2_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "map", "show", "--nonsense")
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    # named by the subcommand that does not know it, and that subcommand's help
    assert err.startswith("psychotact map show: error: unrecognized arguments: --nonsense")
    assert err.strip().endswith("(see psychotact map show --help)")
    code, _, err = run(capsys, "session", "--subject", "demo", "--task", "FD", "--fast")
    assert code == 2 and err.strip() == (
        "psychotact session: error: unrecognized arguments: --fast (see psychotact session --help)"
    )
    code, _, err = run(capsys, "--nonsense")  # before any subcommand: the top's own help
    assert code == 2 and err.strip().endswith("(see psychotact --help)")


def test_a_command_s_option_before_any_command_says_where_it_goes(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Issue 31's walk: `psychotact --stimulator URL` (the app's flag, given before the
    command) got "argument COMMAND: invalid choice: 'sim://'", the URL taken for a command
    and nothing said of the flag. One line naming the form that works, exit 2; nothing
    is started."""
    want = (
        "psychotact: error: --stimulator is an option of a command and goes after it: "
        "psychotact app --stimulator URL (calibrate, doctor, session, stim take it too)"
    )
    for argv in (
        ["--stimulator", "sim://"],
        ["--stimulator=sim://"],
        ["--debug", "--data-dir", "elsewhere", "--stimulator", "sim://"],
    ):
        code, out, err = run(capsys, *argv)
        assert (code, out, err) == (2, "", want + "\n"), argv
    code, _, err = run(capsys, "--subject", "07")  # a flag the app lacks: a command that has it
    assert code == 2 and err.startswith(
        "psychotact: error: --subject is an option of a command and goes after it: "
        "psychotact calibrate --subject ID ("
    ), err
    code, _, err = run(capsys, "--nonsense")  # no command's: argparse's line, as before
    assert code == 2 and "unrecognized arguments: --nonsense" in err


def test_malformed_settings_file_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    cfg = tmp_path / "settings.toml"
    cfg.write_text("global_cap_ma = 99\n")
    code, _, err = run(capsys, "--config", str(cfg), "subject", "list")
    assert code == 2 and "global_cap_ma" in err and str(cfg) in err


def test_module_entry_point_runs_without_traceback(tmp_path: Path) -> None:
    exe = shutil.which("psychotact", path=str(Path(sys.executable).parent))
    proc = subprocess.run(
        [sys.executable, "-m", "psychotact", "validate", str(tmp_path / "none.toml")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert exe is not None


def test_a_subject_id_with_its_folder_prefix_is_the_same_subject() -> None:
    from psychotact.model.subject import Subject, subject_id

    assert subject_id(" sub-07 ") == "07" and Subject(id="sub-P3").id == "P3"
    with pytest.raises(ValueError, match="letters and digits only"):
        subject_id("Jane Doe")
