"""ROS 2 on Zenoh without ROS: rmw_zenoh keys, liveliness tokens and attachments, CDR
messages (via rosbags) and stereo pairing by header stamp; pure, no Zenoh session."""
