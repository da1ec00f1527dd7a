"""The paper's experiment: schedules and summary, test images, the run of processes (started by command, never imported), plots; imports config, bus and core, never nodes."""
