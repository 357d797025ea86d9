"""Write docs/scenarios.md's key tables from the scenario schema (nsb_mujoco.scenario_schema.SCHEMA):
``python tests/write_scenario_docs.py`` after a key was added or changed there; tests/test_scenario_schema.py
fails until it is run."""

from pathlib import Path

from nsb_mujoco.scenario_schema import render_docs, undocumented

DOCS = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"

if __name__ == "__main__":
    text = render_docs(DOCS.read_text())
    DOCS.write_text(text)
    missing = undocumented(text)
    print(f"wrote {DOCS}" + (f"; no table lists {', '.join(missing)}: add a <!-- scenario keys: SECTION --> "
                             "block for its section" if missing else ""))
