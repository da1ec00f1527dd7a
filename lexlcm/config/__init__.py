"""Configuration: YAML loading with extends/--set, the schema of every section, the ``config`` command; imports core, plugins and errors, never bus, nodes or experiment."""
