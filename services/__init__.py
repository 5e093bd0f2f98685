"""stereonav services: one module per process, thin Zenoh shells around common/."""
