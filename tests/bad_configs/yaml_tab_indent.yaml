# expect: YAML syntax error | yaml_tab_indent.yaml:4
extends: default
learner:
	behavior: {type: multi_module_rl}
