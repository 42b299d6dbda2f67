"""Compare rules that choose, per benchmark pair, between the network's refined result and the
learned-correspondence results, from `npt eval --per-pair FILE` lines (no ground truth is read
by a rule; the PMD only scores it).

    ./target/debug/npt eval --no-density --per-pair /tmp/pairs.jsonl --json > /tmp/eval.json
    python -m npt_train.choice_rules /tmp/pairs.jsonl

Each line holds a pair's set and its candidates (refined, learned, learned_network_guess) with
PMD x1e-4, surface fit (m, `npt_geom::metrics::surface_fit`), semantic fit (m, when present) and
edge distortion. Printed: each rule's mean PMD x1e-4 and edge distortion per set, and how often it
took each candidate. The shipped rule is `npt_runtime::pipeline::choose_by_fit` (margin 1.3 on the
surface fit).
"""

from __future__ import annotations

import argparse
import collections
import json

SETS = ("seen", "unseen", "wide_unseen")


def margin_rule(key: str, margin: float):
    """The network unless its `key` is more than `margin` times the closer learned one's."""

    def pick(cs):
        learned = min(cs[1:], key=lambda c: c[key])
        return learned if cs[0][key] > margin * learned[key] else cs[0]

    return pick


def rules(has_semantic: bool):
    out = [(name, lambda cs, k=k: cs[k]) for k, name in
           enumerate(["refined", "learned", "learned_network_guess"])]
    out.append(("best by ground truth (bound)", lambda cs: min(cs, key=lambda c: c["pmd_e4"])))
    keys = ["fit_m"] + (["semantic_fit_m"] if has_semantic else [])
    for key in keys:
        for margin in (1.0, 1.1, 1.2, 1.3, 1.5, 2.0):
            out.append((f"network unless {key} > {margin} x learned", margin_rule(key, margin)))
    return out


def score(lines, pick):
    pmd, ed, taken = collections.defaultdict(list), collections.defaultdict(list), collections.Counter()
    for line in lines:
        c = pick(line["candidates"])
        pmd[line["set"]].append(c["pmd_e4"])
        ed[line["set"]].append(c["edge_distortion"])
        taken[c["candidate"]] += 1
    mean = lambda v: sum(v) / len(v) if v else float("nan")
    return [mean(pmd[s]) for s in SETS], [mean(ed[s]) for s in SETS], dict(taken)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("per_pair", help="npt eval --per-pair output (JSON lines)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    with open(args.per_pair) as f:
        lines = [json.loads(s) for s in f if s.strip()]
    has_semantic = all("semantic_fit_m" in c for line in lines for c in line["candidates"])
    table = {}
    for name, pick in rules(has_semantic):
        pmd, ed, taken = score(lines, pick)
        table[name] = {"pmd_e4": dict(zip(SETS, pmd)), "edge_distortion": dict(zip(SETS, ed)), "taken": taken}
        if not args.json:
            print(f"{name:45s} " + " ".join(f"{x:6.2f}" for x in pmd) + "   ED " +
                  " ".join(f"{x:.3f}" for x in ed) + f"   {taken}")
    if args.json:
        print(json.dumps({"pairs": len(lines), "rules": table}, indent=1))


if __name__ == "__main__":
    main()
