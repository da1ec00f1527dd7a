# expect: extends | expected a .yaml or .yml file | /etc/shadow
# A file that is not YAML is refused by name, never read (its first line was echoed).
extends: /etc/shadow
