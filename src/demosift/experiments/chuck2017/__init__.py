"""Chuck et al. 2017 end to end on a simulated task (the paper's: part extraction).

The paper's protocol (sections IV and VII): 8 operators each demonstrate the same 60 training
initial states; for every operator and every treatment of their data a policy is trained with
the same number of iterations and rolled out on the same 30 test initial states (100 steps).
The headline is the mean success over operators, and each treatment's paired difference to the
baseline with its standard error (figure 1).

:func:`run_chuck2017` runs that protocol and returns a :class:`Chuck2017Results`;
:mod:`demosift.experiments.chuck2017_report` turns it into tables, figures and a report.

One module per concern:

- :mod:`.config`: :class:`Chuck2017Config`, its presets, the paper's numbers;
- :mod:`.treatments`: the registry of treatments (:func:`register_treatment`);
- :mod:`.metrics`: detection quality per operator, paired tables over a run;
- :mod:`.results`: :class:`Chuck2017Results` and its files;
- :mod:`.run`: jobs, scoring, training and evaluation; the job cache is
  :mod:`demosift.experiments.cache`, the task (simulator, expert, states)
  :mod:`demosift.experiments.tasks`.
"""

from demosift.experiments.cache import code_fingerprint
from demosift.experiments.chuck2017.config import (
    CACHE_VERSION,
    PAPER_DIFFERENCE,
    PAPER_SUCCESS,
    PAPER_TRAINING_ERROR,
    Chuck2017Config,
    main_treatments,
)
from demosift.experiments.chuck2017.metrics import runs_table, seeds_of
from demosift.experiments.chuck2017.results import Chuck2017Results
from demosift.experiments.chuck2017.run import (
    build_treatments,
    evaluate_policy,
    operator_report,
    run_chuck2017,
    score_dataset,
    simulate_dataset,
    train_and_evaluate,
)
from demosift.experiments.chuck2017.treatments import (
    TREATMENTS,
    Treatment,
    TreatmentContext,
    get_treatment,
    register_treatment,
    sweep_name,
    treatment_labels,
)

MAIN_TREATMENTS = main_treatments()
"""The treatments registered when this package was imported (``Chuck2017Config``'s default)."""
TREATMENT_LABELS = treatment_labels()
"""Report label of each registered treatment."""
LCC_TREATMENTS = frozenset(name for name, t in TREATMENTS.items() if t.needs_scores)

__all__ = [
    "CACHE_VERSION",
    "LCC_TREATMENTS",
    "MAIN_TREATMENTS",
    "PAPER_DIFFERENCE",
    "PAPER_SUCCESS",
    "PAPER_TRAINING_ERROR",
    "TREATMENTS",
    "TREATMENT_LABELS",
    "Chuck2017Config",
    "Chuck2017Results",
    "Treatment",
    "TreatmentContext",
    "build_treatments",
    "code_fingerprint",
    "evaluate_policy",
    "get_treatment",
    "register_treatment",
    "run_chuck2017",
    "runs_table",
    "score_dataset",
    "seeds_of",
    "simulate_dataset",
    "operator_report",
    "sweep_name",
    "train_and_evaluate",
]
