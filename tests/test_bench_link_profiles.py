"""Issue 30 item 4: the probed profile ships beside the benches, `bench link --profile PATH`
loads it and says the facts it holds, and no stimulator setting finds it by name."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from psychotact.bench import link
from psychotact.cli import main
from psychotact.errors import InputError
from psychotact.stim.profile_files import load_profile

ROOT = Path(__file__).resolve().parents[1]  # the checkout: the README names the path in it
PROBED = Path(link.__file__).parent / "profiles" / "tactility64-probed16.toml"  # as installed


def test_the_probed_profile_is_the_packaged_one_with_item_4s_facts() -> None:
    probed, packaged = load_profile(PROBED), load_profile(link.DEFAULT_PROFILE)
    assert probed.encoding.velec_ids == tuple(range(1, 17))
    assert probed.encoding.unlisted_pads == "kept"
    assert probed.link.line_ending == "\n"
    # nothing else differs: the figures under it differ from the default's by these facts
    same = probed.model_copy(
        update={
            "name": packaged.name,
            "description": packaged.description,
            "link": probed.link.model_copy(update={"line_ending": packaged.link.line_ending}),
            "encoding": probed.encoding.model_copy(
                update={
                    "velec_ids": packaged.encoding.velec_ids,
                    "unlisted_pads": packaged.encoding.unlisted_pads,
                }
            ),
        }
    )
    assert same == packaged
    assert "NOT A REAL BOX" in PROBED.read_text(encoding="utf-8")


def test_no_stimulator_setting_finds_the_probed_profile_by_name() -> None:
    # no box is known to keep unlisted pads: a session on one that drops them would record
    # pads as running that were not
    with pytest.raises(InputError, match="no stimulator profile"):
        load_profile(load_profile(PROBED).name)


def test_the_readme_names_the_probed_profile_for_bench_link() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert (ROOT / link.PROBED_PROFILE).read_bytes() == PROBED.read_bytes()
    assert f"bench link --clock simulated --profile {link.PROBED_PROFILE}" in readme


def test_bench_link_loads_the_probed_profile_and_states_its_facts(
    capsys: pytest.CaptureFixture,
) -> None:
    args = ["bench", "link", "--clock", "simulated", "--only", "fd-touches", "--seeds", "1"]
    assert main([*args, "--profile", str(PROBED), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    facts = out["profile_facts"]
    assert facts["name"] == "tactility64-probed16"
    assert facts["velec_ids"] == list(range(1, 17))
    assert facts["unlisted_pads"] == "kept"
    assert facts["line_ending"] == "LF"
    assert "after the previous reply" in facts["pipelining"]
    goals = out["goals"]
    assert goals["fd-touches_bytes_ratio_at_least"]["met"] in (True, False)
    # the share of the proven best is the default profile's goal only
    assert "fd-touches_bytes_share_of_best_at_least" not in goals
    line = link._facts_line(facts)
    assert "16 velec ids (1, 2, 3" in line and "left out of a redefinition kept" in line
    assert "line ending LF" in line


def test_bench_link_says_the_default_profiles_facts_in_its_table(
    capsys: pytest.CaptureFixture,
) -> None:
    args = ["bench", "link", "--clock", "simulated", "--only", "fd-touches", "--seeds", "1"]
    assert main(args) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("profile tactility64: 7 velec ids (10, 11, 12, 13, 14, 15, 16)")
    assert "left out of a redefinition unknown; line ending CR LF" in first
