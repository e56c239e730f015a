"""superb_experiments."""
