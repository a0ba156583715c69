"""docs/parameters.md is generated from the nodes' parameter tables and must be current."""

from __future__ import annotations

from scripts import load_script

parameters_doc = load_script("parameters_doc")


def test_the_committed_parameter_doc_is_what_the_nodes_declare() -> None:
    assert parameters_doc.main(["--check"]) == 0, "run: .venv/bin/python launch_scripts/parameters_doc.py"


def test_the_doc_lists_every_parameter_of_both_nodes() -> None:
    text = parameters_doc.render()
    for spec in (*parameters_doc.SIM_PARAMETERS, *parameters_doc.AGENT_PARAMETERS, *parameters_doc.LEARNER_OVERRIDES):
        assert f"| `{spec.name}` |" in text, spec.name
