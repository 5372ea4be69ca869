import numpy as np
import pytest

from demosift.clean import CleaningMethod, CleaningResult, IssueReport, JitterCorrection, Pipeline
from demosift.clean.treatments import remove_flagged
from demosift.data.synthetic import make_demos
from demosift.errors import ConfigError


class DropEveryFifth(CleaningMethod):
    """A small real method: flags every fifth frame and removes it."""

    name = "every_fifth"

    def score(self, demos):
        flagged = np.arange(demos.n_frames) % 5 == 0
        return IssueReport(self.name, "frame", flagged.astype(float), flagged)

    def clean(self, demos):
        report = self.score(demos)
        out, _ = remove_flagged(demos, report.is_issue)
        return CleaningResult(out, [report])


def test_pipeline_runs_steps_in_order_with_one_report_list():
    demos = make_demos(4, 30, jitter_std=0.1, seed=0)
    before = demos.actions.copy()
    seen = []
    result = Pipeline([DropEveryFifth(), JitterCorrection()]).clean(
        demos, on_step=lambda i, s: seen.append((i, type(s).__name__))
    )
    assert seen == [(0, "DropEveryFifth"), (1, "JitterCorrection")]
    assert [r.method for r in result.reports] == ["every_fifth", "jitter"]
    assert len(result.reports[0].scores) == demos.n_frames
    assert len(result.reports[1].scores) == result.demos.n_frames == demos.n_frames - 24
    assert np.array_equal(demos.actions, before)
    # the same as running the two steps by hand
    by_hand = JitterCorrection().clean(DropEveryFifth().clean(demos).demos).demos
    np.testing.assert_array_equal(result.demos.actions, by_hand.actions)
    np.testing.assert_array_equal(
        result.demos.annotations["original_actions"], demos.actions[np.arange(120) % 5 != 0]
    )


def test_any_order_and_nesting():
    demos = make_demos(4, 30, jitter_std=0.1, seed=1)
    a = Pipeline([JitterCorrection(), DropEveryFifth()]).clean(demos)
    b = Pipeline([DropEveryFifth(), JitterCorrection()]).clean(demos)
    assert a.demos.n_frames == b.demos.n_frames
    assert not np.allclose(a.demos.actions, b.demos.actions)  # order matters, both allowed
    nested = Pipeline([Pipeline([JitterCorrection()]), DropEveryFifth()]).clean(demos)
    assert [r.method for r in nested.reports] == ["jitter", "every_fifth"]
    np.testing.assert_array_equal(nested.demos.actions, a.demos.actions)


def test_pipeline_rejects_bad_steps():
    demos = make_demos(2, 10)
    with pytest.raises(ConfigError, match="at least one"):
        Pipeline([]).clean(demos)
    with pytest.raises(ConfigError, match="step 1"):
        Pipeline([JitterCorrection(), "jitter"]).clean(demos)
    assert "JitterCorrection(order=5" in repr(Pipeline([JitterCorrection()]))
