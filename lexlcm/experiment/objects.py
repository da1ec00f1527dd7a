"""``lexlcm objects``: draw an object set from a seed, or check any object set.

``lexlcm objects generate --seed N --out FILE`` writes a set drawn by
:mod:`bullet_world.generate` that passed both checks of :mod:`bullet_world.checks`;
``lexlcm objects check FILE`` runs the same two checks on any object file and
prints them. Exit status: 0 when both pass, 1 when a check fails, 2 when the
file cannot be read or is not a valid object set (one line naming file and key).
The shipped experiment runs on a generated set unchanged:
``lexlcm run --set world.objects=FILE``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from lexlcm.errors import LexlcmError

__all__ = ["main", "check_main", "generate_main"]

#: Exit status of ``lexlcm objects check`` when a check fails.
EXIT_CHECK_FAILED = 1


def _print_checks(physics, difficulty) -> None:
    from bullet_world.checks import format_difficulty, format_physics

    print("physics: the kick table, one kick per trial, the long axis along and across "
          "the kick in turn")
    print(format_physics(physics))
    print()
    print("difficulty: colour alone, nearest training object by chi-square of UV histograms")
    print(format_difficulty(difficulty))


def generate_main(args) -> int:
    """``lexlcm objects generate``: draw, check, write."""
    from bullet_world.generate import generate_object_set, object_set_yaml

    if args.seed < 0:
        raise LexlcmError(f"--seed: expected a non-negative integer, got {args.seed}")
    start = time.perf_counter()

    def progress(line: str) -> None:
        if not args.quiet:
            print(f"  {line}", file=sys.stderr, flush=True)

    generated = generate_object_set(args.seed, trials=args.trials, views=args.views,
                                    progress=progress)
    path = Path(args.out)
    try:
        path.write_text(object_set_yaml(generated), encoding="utf-8")
    except OSError as e:
        raise LexlcmError(f"cannot write {path}: {e.strerror or e}") from e
    _print_checks(generated.physics, generated.difficulty)
    redrawn = sum(generated.shape_attempts.values())
    print(f"\nwrote {path} (seed {args.seed}: {redrawn} shape redraw(s), "
          f"{generated.colour_attempts} colour draw(s), {time.perf_counter() - start:.1f} s)")
    return 0


def check_main(args) -> int:
    """``lexlcm objects check``: both checks on a file."""
    from bullet_world.checks import check_difficulty, check_physics
    from bullet_world.object_set import load_objects

    objects = load_objects(args.file)
    start = time.perf_counter()
    physics = check_physics(objects, trials=args.trials)
    difficulty = check_difficulty(objects, views=args.views)
    _print_checks(physics, difficulty)
    passed = all(r.passed for r in physics) and difficulty.passed
    failed = [r.name for r in physics if not r.passed]
    verdict = "both checks pass" if passed else "; ".join(
        ([f"physics fails ({', '.join(failed)})"] if failed else [])
        + ([] if difficulty.passed else ["difficulty fails"]))
    print(f"\n{objects.source}: {verdict} ({args.trials} kicks, {args.views} views per "
          f"object, {time.perf_counter() - start:.1f} s)")
    return 0 if passed else EXIT_CHECK_FAILED


def main(args) -> int:
    """Dispatch ``lexlcm objects ACTION``."""
    from bullet_world.checks import DEFAULT_TRIALS, DEFAULT_VIEWS

    for name, default, minimum in (("trials", DEFAULT_TRIALS, 2), ("views", DEFAULT_VIEWS, 1)):
        value = getattr(args, name)
        if value is None:
            setattr(args, name, default)
        elif value < minimum:
            # a kick along and one across the axis at the least
            raise LexlcmError(f"--{name}: expected an integer >= {minimum}, got {value}")
    return {"generate": generate_main, "check": check_main}[args.action](args)
