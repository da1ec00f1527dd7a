# expect: not UTF-8 text | byte 0xe9 at offset
# A config saved as Latin-1: the word below is caf\xe9 in Latin-1.
extends: default
experiment:
  training_objects: [café]
