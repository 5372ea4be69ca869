"""Property: every mutated dataset gives a clean one-line error or a load equal to the valid data.

See :mod:`tests.fuzz.corpus` for the formats, the mutations and the outcomes. The default run
draws a few hundred cases with hypothesis; the slow run goes through 2,400 cases spread evenly
over formats and mutations (``python -m tests.fuzz.counts`` prints the same counts as a table).
"""

from __future__ import annotations

import collections

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tests.fuzz.corpus import FIXTURES, FORMATS, N_BASES, Case, Corpus, case_list, mutations

pytestmark = pytest.mark.skipif(not FIXTURES.is_dir(), reason="LeRobot fixtures not present")
ALLOWED = ("error", "equal", "undetectable")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    corpus = Corpus(tmp_path_factory.mktemp("fuzz"))
    yield corpus
    corpus.close()


@st.composite
def cases(draw) -> Case:
    fmt = draw(st.sampled_from(FORMATS))
    return Case(
        fmt,
        draw(st.integers(0, N_BASES - 1)),
        draw(st.sampled_from(sorted(mutations(fmt)))),
        draw(st.integers(0, 2**31 - 1)),
    )


@settings(
    max_examples=300,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(case=cases())
def test_mutation_errors_cleanly_or_loads_equal(corpus, case):
    outcome = corpus.run(case)
    assert outcome.label in ALLOWED, f"{case}: {outcome.label} {outcome.detail}"


def test_unmutated_bases_load_equal_to_themselves(corpus):
    from tests.fuzz.corpus import read_all, same_data

    for fmt in FORMATS:
        for base in range(corpus.bases(fmt)):
            path, reference = corpus.base(fmt, base)
            assert same_data(read_all(path), reference), (fmt, base)


@pytest.mark.slow
def test_2400_cases_no_crash_and_nothing_silently_wrong(corpus):
    counts: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    bad = []
    for case in case_list(2400, seed=1):
        outcome = corpus.run(case)
        counts[case.fmt][outcome.label] += 1
        if outcome.label not in ALLOWED:
            bad.append(f"{case}: {outcome.label} {outcome.detail}")
    assert sum(sum(c.values()) for c in counts.values()) == 2400
    assert all(counts[f]["error"] > 0 for f in FORMATS)  # the mutations do break things
    assert not bad, "\n".join(bad[:20])
