"""Count fuzz outcomes per format: ``python -m tests.fuzz.counts --cases 2000``.

Prints a table of formats x outcomes (see :mod:`tests.fuzz.corpus`) and the first examples of
each bad outcome. Address space is capped (``--max-gb``) so a reader that allocates a huge
declared shape fails with MemoryError (counted as a crash) instead of taking the machine.
"""

from __future__ import annotations

import argparse
import collections
import json
import resource
import sys
import time

from tests.fuzz.corpus import FORMATS, Corpus, case_list

OUTCOMES = ("error", "equal", "undetectable", "wrong", "crash")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-gb", type=float, default=8.0)
    parser.add_argument("--examples", type=int, default=4)
    parser.add_argument("--json", help="also write the counts and examples here")
    args = parser.parse_args(argv)
    limit = int(args.max_gb * 1024**3)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    counts: dict[str, collections.Counter] = {f: collections.Counter() for f in FORMATS}
    examples: dict[str, list[str]] = collections.defaultdict(list)
    by_mutation: collections.Counter = collections.Counter()
    corpus = Corpus()
    start = time.perf_counter()
    try:
        for case in case_list(args.cases, args.seed):
            outcome = corpus.run(case)
            counts[case.fmt][outcome.label] += 1
            if outcome.label in ("crash", "wrong"):
                by_mutation[(case.fmt, case.mutation, outcome.label)] += 1
                key = f"{case.fmt}/{outcome.label}"
                if len(examples[key]) < args.examples:
                    examples[key].append(f"{case.mutation} seed={case.seed}: {outcome.detail}")
    finally:
        corpus.close()
    elapsed = time.perf_counter() - start
    print(f"{args.cases} cases in {elapsed:.0f} s")
    print(f"{'format':<18}" + "".join(f"{o:>14}" for o in OUTCOMES))
    total: collections.Counter = collections.Counter()
    for fmt in FORMATS:
        total.update(counts[fmt])
        print(f"{fmt:<18}" + "".join(f"{counts[fmt][o]:>14}" for o in OUTCOMES))
    print(f"{'all':<18}" + "".join(f"{total[o]:>14}" for o in OUTCOMES))
    for (fmt, mutation, label), n in sorted(by_mutation.items()):
        print(f"  {label:<6} {fmt}/{mutation}: {n}")
    for key, lines in sorted(examples.items()):
        print(key)
        for line in lines:
            print("   ", line)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "cases": args.cases,
                    "counts": {f: dict(c) for f, c in counts.items()},
                    "by_mutation": {"/".join(k): v for k, v in by_mutation.items()},
                    "examples": examples,
                },
                fh,
                indent=2,
            )
    return 0 if total["crash"] == 0 and total["wrong"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
