"""File formats: people tracks, ROS maps, the ETH scenes, the published data layout and model files."""
