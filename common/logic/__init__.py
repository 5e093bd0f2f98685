"""What the services do between receiving and publishing, without Zenoh."""
