"""`reactor bench balance --reactors streamed`: the model's streamed reactions to the file's
actors go through the balanced retargeting and free-root physics in place of the file's
reactors, and the report says which."""

from __future__ import annotations

import json

from controller.cli import main

DATA = "controller/data/demo_actor.h5"  # the bundled clips, ReGenNet layout (actor and reactor)


def test_streamed_reactions_are_benched_in_place_of_the_files_reactors(tmp_path):
    args = ["bench", "balance", "--data", DATA, "--robot", "op3", "--legs", "stand", "--clips", "1",
            "--all-cores"]
    assert main(args + ["--out", str(tmp_path / "real.json")]) == 0
    assert main(args + ["--reactors", "streamed", "--out", str(tmp_path / "gen.json")]) == 0
    real, gen = (json.loads((tmp_path / f).read_text()) for f in ("real.json", "gen.json"))
    assert (real["reactors"], gen["reactors"]) == ("real", "streamed") and gen["model"].endswith("nano")
    r, g = real["robots"]["op3"], gen["robots"]["op3"]
    assert r["clips"] == g["clips"] == 1 and r["frames"] == g["frames"]
    assert g["stand"]["per_clip"][0]["clip"] == r["stand"]["per_clip"][0]["clip"]
    assert g["pinned_ik"]["upper_error_m"] != r["pinned_ik"]["upper_error_m"]  # another reactor
    assert g["stand"]["falls"] == 0


def test_streaming_needs_a_trained_causal_model(tmp_path, capsys):
    assert main(["bench", "balance", "--data", DATA, "--robot", "op3", "--clips", "1",
                 "--reactors", "streamed", "--model", str(tmp_path / "none")]) == 2
    assert "no checkpoint there" in capsys.readouterr().err
