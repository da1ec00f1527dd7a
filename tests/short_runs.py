"""The experiment shortened for end-to-end tests: every phase, a few trials each.

Real processes, real physics and rendering, the default config's learner; only the
schedule is short (and the test images few), so a run takes seconds.
"""

from __future__ import annotations


def short_run_yaml(*, phase1_trials: int = 4, phase1_blocks: int = 1, phase3_trials: int = 2,
                   test_images_per_object: int = 3) -> str:
    """A config file's text: ``extends: default`` with short phases."""
    return ("extends: default\n"
            "experiment:\n"
            f"  phase1_trials: {phase1_trials}\n"
            f"  phase1_blocks: [{phase1_blocks}]\n"
            "  phase2_repetitions: 1\n"
            f"  phase3_trials: {phase3_trials}\n"
            f"  test_images_per_object: {test_images_per_object}\n")
