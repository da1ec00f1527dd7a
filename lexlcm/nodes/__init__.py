"""The processes on the bus (learner, caregiver, replay world), thin shells over the core; import bus, config, core, experiment and tools."""
