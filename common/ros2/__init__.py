"""ROS 2 on Zenoh without ROS: rmw_zenoh keys, liveliness tokens and attachments, CDR
messages (via rosbags), stereo pairing by header stamp (all pure), and our node's
publisher and image subscriptions on a session (``node``, through the bus's entities)."""
