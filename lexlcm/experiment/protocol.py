"""The paper's experiment as data: schedules of the three phases, and the summary.

Pure functions (no transport, no simulator) so that the caregiver node, the
tests and the plots agree on one definition.

Event log (``events.jsonl``, one JSON object a line, written by the caregiver):

``{"event": "phase", "phase": 1|2|3, ...}``
``{"event": "trial", "phase": 1|3, "trial": global index, "phase_trial": index in phase,
   "object": name, "module": m, "created": bool, "n_modules": n, "reliability": [...],
   "action_value_error": [...], "rewards": [...], "actions": [...], "steps": n,
   "kicks": n, "reason": "kicks_done"|"object_lost"|"step_limit"|...}``
``{"event": "label", "count": k, "object": name, "word": w, "labels": [...],
   "hebbian": [[...]]}``   (the Hebbian weights after the k-th label; Fig. 12)
``{"event": "evaluation", "trial": t (phase-3 trials done), "mean": x,
   "per_object": {name: x}, "paths": {"behavior": n, "label": n, "none": n}}``  (Fig. 13)
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: the phase-3 trial at which the paper's success figure is read (section 3.5, Fig. 13)
SUCCESS_TRIAL = 12


def phase1_schedule(objects: Sequence[str], blocks: Sequence[int], total: int,
                    rng: np.random.Generator | None = None) -> list[str]:
    """The object of every phase-1 trial (section 3.3).

    Rounds go over the training objects in order; in round ``r`` each object is
    presented for ``blocks[r]`` trials in a row (the last block length repeats),
    the object switching after each block. With blocks [5, 3, 2, 1] and four
    objects: 5 trials of each in the first 20, 3 of each in the next 12, ...
    With ``rng`` the order of the objects is shuffled in each round.

    >>> phase1_schedule(["a", "b"], [2, 1], 6)
    ['a', 'a', 'b', 'b', 'a', 'b']
    """
    if not objects:
        raise ValueError("phase 1 needs at least one training object")
    if not blocks or any(b < 1 for b in blocks):
        raise ValueError(f"block lengths must be positive integers, got {list(blocks)}")
    out: list[str] = []
    r = 0
    while len(out) < total:
        block = blocks[min(r, len(blocks) - 1)]
        order = list(objects)
        if rng is not None:
            order = [order[i] for i in rng.permutation(len(order))]
        for name in order:
            out.extend([name] * block)
        r += 1
    return out[:total]


def phase2_schedule(objects: Sequence[str], repetitions: int,
                    rng: np.random.Generator) -> list[str]:
    """Objects whose labels are given in phase 2: each ``repetitions`` times, in random
    order (section 3.4)."""
    items = [name for name in objects for _ in range(repetitions)]
    return [items[i] for i in rng.permutation(len(items))]


def phase3_schedule(objects: Sequence[str], trials: int, order: str,
                    rng: np.random.Generator) -> list[str]:
    """The new object of every phase-3 trial (section 3.5): round robin or shuffled rounds."""
    out: list[str] = []
    while len(out) < trials:
        round_ = list(objects)
        if order == "shuffled":
            round_ = [round_[i] for i in rng.permutation(len(round_))]
        out.extend(round_)
    return out[:trials]


def read_events(path: str | Path) -> list[dict[str, Any]]:
    """The events of an ``events.jsonl``; a torn last line (a killed writer) is skipped."""
    events = []
    lines = Path(path).read_text().splitlines()
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            if i == len(lines) - 1:
                break
            raise
    return events


def summarize(events: Iterable[dict[str, Any]], *, seed: int,
              training_objects: Sequence[str], labels: dict[str, str],
              first_block: dict[str, int] | None = None) -> dict[str, Any]:
    """The ``summary.json`` of a run (issue 5), from its event log.

    Args:
        events: the run's events.
        seed: the run's seed.
        training_objects: names of the phase-1 objects.
        labels: object name -> the caregiver's word for it.
        first_block: object name -> length of its first block (trials of that object
            before ``module_consistency`` starts counting); default 0.
    """
    events = list(events)
    trials1 = [e for e in events if e.get("event") == "trial" and e.get("phase") == 1]
    trials3 = [e for e in events if e.get("event") == "trial" and e.get("phase") == 3]
    label_events = [e for e in events if e.get("event") == "label"]
    evaluations = [e for e in events if e.get("event") == "evaluation"]

    modules = max((int(e["n_modules"]) for e in trials1), default=0)
    object_module: dict[str, int | None] = {}
    module_consistency: dict[str, float | None] = {}
    first_block = first_block or {}
    for name in training_objects:
        chosen = [int(e["module"]) for e in trials1 if e["object"] == name]
        identified = [m for m in chosen if m >= 0]  # -1: a trial no module learnt
        if not identified:
            object_module[name], module_consistency[name] = None, None
            continue
        best = Counter(identified).most_common(1)[0][0]
        object_module[name] = best
        after = chosen[first_block.get(name, 0):]
        module_consistency[name] = (sum(1 for m in after if m == best) / len(after)
                                    if after else None)

    hebbian_bijection = False
    hebbian_strongest: dict[str, str | None] = {}
    if label_events:
        last = label_events[-1]
        words = list(last["labels"])
        weights = np.asarray(last["hebbian"], dtype=np.float64)
        strongest = []
        ok = True
        for name in training_objects:
            m = object_module.get(name)
            if m is None or weights.ndim != 2 or m >= weights.shape[0] or weights.shape[1] == 0:
                hebbian_strongest[name] = None
                ok = False
                continue
            n = int(np.argmax(weights[m]))
            word = words[n]
            hebbian_strongest[name] = word
            strongest.append(n)
            ok = ok and word == labels.get(name) and weights[m, n] > 0
        hebbian_bijection = ok and len(set(strongest)) == len(strongest) == len(training_objects)

    success = [{"trial": int(e["trial"]), "mean": float(e["mean"]),
                "per_object": {k: float(v) for k, v in e["per_object"].items()}}
               for e in evaluations]
    trials_to_80 = next((s["trial"] for s in success if s["mean"] >= 0.8), None)
    return {
        "seed": int(seed),
        "modules": modules,
        "modules_final": max((int(e["n_modules"]) for e in trials1 + trials3), default=0),
        "object_module": object_module,
        "module_consistency": module_consistency,
        "hebbian_bijection": bool(hebbian_bijection),
        "hebbian_strongest_label": hebbian_strongest,
        "labels_given": len(label_events),
        "phase1_trials": len(trials1),
        "phase3_trials": len(trials3),
        "phase3_object_module": _phase3_modules(trials3),
        "phase3_identified": _phase3_identified(trials3, object_module, labels),
        "success": success,
        "success_before": success[0]["mean"] if success and success[0]["trial"] == 0 else None,
        "success_at_12": next((s["mean"] for s in success if s["trial"] == SUCCESS_TRIAL), None),
        "success_final": success[-1]["mean"] if success else None,
        "trials_to_80": trials_to_80,
    }


def _phase3_identified(trials3: list[dict[str, Any]], object_module: dict[str, int | None],
                       labels: dict[str, str], before: int = SUCCESS_TRIAL
                       ) -> dict[str, dict[str, int]]:
    """New object -> ``{"trials": n, "identified": k}``: of its phase-3 trials before
    trial ``before`` (the success criterion's), the ``k`` whose module was that of the
    training object with its word (``object_module``; module indices as the trial events
    give them). A new object named wrongly with ``k == n`` was told by its behaviour and
    misnamed by its look (the behaviour categoriser); with ``k < n`` its behaviour was
    not told (the behaviour learner)."""
    word_module = {labels.get(name): m for name, m in object_module.items() if m is not None}
    out: dict[str, dict[str, int]] = {}
    for name in sorted({e["object"] for e in trials3}):
        chosen = [int(e["module"]) for e in trials3
                  if e["object"] == name and int(e.get("phase_trial", 0)) < before]
        target = word_module.get(labels.get(name))
        out[name] = {"trials": len(chosen),
                     "identified": sum(1 for m in chosen if target is not None and m == target)}
    return out


def _phase3_modules(trials3: list[dict[str, Any]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for name in sorted({e["object"] for e in trials3}):
        chosen = [int(e["module"]) for e in trials3 if e["object"] == name]
        chosen = [m for m in chosen if m >= 0]  # -1: a trial no module learnt
        if chosen:
            out[name] = Counter(chosen).most_common(1)[0][0]
    return out
