"""Baseline + targeted repair with the lead detector (registered here only, not in the registry)."""

from demosift.experiments.chuck2017.config import Chuck2017Config
from demosift.experiments.chuck2017.run import run_chuck2017
from demosift.experiments.chuck2017.treatments import register_treatment
from demosift.experiments.chuck2017_report import write_report


@register_treatment("jitter_targeted_lead", "JC targeted (lead)")
def _lead(ctx):
    from demosift.clean.jitter_targeted import TargetedJitterCorrection

    result = TargetedJitterCorrection(seed=ctx.data_seed, detector="lead").clean(ctx.op)
    ctx.reports["jitter_targeted"] = result.report
    return result.demos


cfg = Chuck2017Config.paper(
    policy="mlp",
    data_seeds=(0, 1, 2),
    train_seeds=(0,),
    treatments=("baseline", "jitter_targeted_lead"),
    cutoff_sweep=(),
    n_jobs=1,
)
res = run_chuck2017(cfg, cache_dir="cache")
write_report(res, "report")
print("done")
