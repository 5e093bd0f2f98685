"""Recording the bus into MCAP and replaying it."""
