"""What travels on the bus: key expressions, versioned msgpack messages, image payloads."""
