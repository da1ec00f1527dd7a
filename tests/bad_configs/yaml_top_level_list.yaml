# expect: expected a mapping at the top level, got list
- extends: default
- seed: 3
