# expect: YAML syntax error | yaml_python_tag.yaml:3 | python/object/apply
extends: default
seed: !!python/object/apply:os.system ["echo pwned"]
