"""The pure learning core: no lcm, pybullet or serial imports (tests/test_core_imports.py)."""
