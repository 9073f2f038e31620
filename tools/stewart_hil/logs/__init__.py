"""A rig run's LCM log: reading and the report (`report`), the bus's frames (`canlog`,
`can_codec`), the animation, and the exports (CSV, candump, MCAP)."""
