"""Write docs/results/fetchpush/ from the protocol run's results (run_protocol.py's output)."""

import json
import sys
from pathlib import Path

from demosift.experiments.chuck2017 import Chuck2017Results
from demosift.experiments.chuck2017_report import write_report
from demosift.experiments.fetchpush import recipe_section, targets_section

here = Path(__file__).parent
results = Chuck2017Results.load(sys.argv[1])
reference = json.loads((here.parent / "chuck2017-auto" / "results.json").read_text())["summary"]
recipe = json.loads((here / "recipe.json").read_text())["candidates"]
notes_file = here / "targets_notes.json"
notes = json.loads(notes_file.read_text()) if notes_file.exists() else []
summary = write_report(
    results,
    here,
    sections=lambda s: [targets_section(s, reference, notes), recipe_section(recipe)],
)
print(
    json.dumps({k: round(100 * v["mean"], 1) for k, v in summary["difference_to_baseline"].items()})
)
