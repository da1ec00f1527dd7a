# expect: learner.association.import | cannot import plugin module 'no_such_plugin_module'
extends: default
learner:
  association: {type: hebbian, import: no_such_plugin_module}
