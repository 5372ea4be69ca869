"""Write docs/results/fetchpush/ from the protocol run's results (run_protocol.py's output).

``python assemble.py RESULTS_DIR``; ``notes.json`` (written after reading the results) holds the
report's prose: ``targets`` (why each target holds or not) and ``run`` (how the run was sized).
"""

import json
import sys
from pathlib import Path

from demosift.experiments.chuck2017 import Chuck2017Results
from demosift.experiments.chuck2017_report import write_report
from demosift.experiments.document import Bullets, Section
from demosift.experiments.fetchpush import recipe_section, targets_section

here = Path(__file__).parent
results = Chuck2017Results.load(sys.argv[1])
reference = json.loads((here.parent / "chuck2017-auto" / "results.json").read_text())["summary"]
recipe = json.loads((here / "recipe.json").read_text())["candidates"]
notes_file = here / "notes.json"
notes = json.loads(notes_file.read_text()) if notes_file.exists() else {}


def sections(summary):
    out = [targets_section(summary, reference, notes.get("targets", []))]
    if notes.get("run"):
        out.append(Section("How this run was sized", [Bullets(notes["run"])]))
    return [*out, recipe_section(recipe)]


summary = write_report(results, here, sections=sections)
diffs = summary["difference_to_baseline"]
print(json.dumps({k: round(100 * v["mean"], 1) for k, v in diffs.items()}))
